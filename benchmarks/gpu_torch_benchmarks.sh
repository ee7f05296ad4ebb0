#!/usr/bin/env bash
# The torch-only GPU benchmarks in one call (physics losses, training step), for
# a GPU machine without internet: the bodies made by `HUMOS_SIM_CACHE_DIR=.bodycache humos-sim
# train --config demo-small --prepare-only` in $HUMOS_SIM_CACHE_DIR (default .bodycache).
# Results go to $OUT (default ./gpu_out). DEMO=1 also times the demo-small config. PHYSICS_ARGS
# replaces the physics benchmark's arguments; TRAIN_S=0 skips the training step; TRAIN_MIN=m
# then trains demo-small for m minutes into $OUT/demo (`humos-sim train`, resumable).
set -u
OUT="${OUT:-gpu_out}"
mkdir -p "$OUT"
export PYTHONPATH=${PYTHONPATH:+$PYTHONPATH:}$PWD PYTHONUNBUFFERED=1 HUMOS_SIM_CACHE_DIR=${HUMOS_SIM_CACHE_DIR:-$PWD/.bodycache}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv
timeout "${PHYSICS_S:-120}" python3 benchmarks/physics_losses.py ${PHYSICS_ARGS:---devices cuda} 2>&1 | tee "$OUT/physics_gpu.log"
# The published config (full mesh, T = 200, batch 60) on the 4 full preset bodies of the cache.
[ "${TRAIN_S:-90}" != 0 ] && timeout "${TRAIN_S:-90}" python3 benchmarks/train_step.py --device cuda --config published --set target.bank_size=4 \
  --steps 6 --warmup 2 --json "$OUT/train_step_published.json" 2>&1 | tail -25 | tee "$OUT/train_step_published.log"
if [ -n "${DEMO:-}" ]; then
  timeout 60 python3 benchmarks/train_step.py --device cuda --config demo-small --breakdown \
    --json "$OUT/train_step_demo.json" 2>&1 | tail -25 | tee "$OUT/train_step_demo.log"
fi
if [ -n "${TRAIN_MIN:-}" ]; then
  python3 -c "from humos_sim.cli import main; main()" train --config demo-small --out "$OUT/demo" --device cuda \
    --time-limit "$TRAIN_MIN" 2>&1 | grep -v Warning | tail -25 | tee "$OUT/train_demo.log"
fi
