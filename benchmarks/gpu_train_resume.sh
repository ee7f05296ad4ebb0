#!/usr/bin/env bash
# GPU training call: resumes a demo-small run on a GPU machine with no internet and
# brings back what fits the device tool's return limits (16 MiB a file: model.pt, metrics.csv,
# config.json and the log; the ~23 MB resumable checkpoints stay behind).
#   Here:  RUN=runs/demo bash benchmarks/gpu_train_resume.sh --pack   -> .gpucarry/resume
#   There: TRAIN_MIN=8 OUT=$OUT bash benchmarks/gpu_train_resume.sh     (carry .gpucarry/resume)
# Then copy $OUT/model.pt over humos_sim/assets/humos-demo-small.pt (<= 20 MB) if it is better.
set -uo pipefail
CARRY=${CARRY:-.gpucarry}/resume
if [ "${1:-}" = "--pack" ]; then
  set -e
  rm -rf "$CARRY" && mkdir -p "$CARRY"
  latest=$(ls "${RUN:?set RUN to the run directory}"/ckpt-*.pt | sort | tail -1)
  cp "$latest" "$RUN/config.json" "$RUN/metrics.csv" "$CARRY/"
  tar -C .bodycache -cJf "$CARRY/bodies.tar.xz" .
  du -sb "$CARRY"
  exit 0
fi
OUT="${OUT:-gpu_out}"
mkdir -p "$OUT" /tmp/bodies /tmp/run
tar -C /tmp/bodies -xJf "$CARRY/bodies.tar.xz" || exit 1
cp "$CARRY"/ckpt-*.pt "$CARRY/config.json" "$CARRY/metrics.csv" /tmp/run/ || exit 1
export PYTHONPATH=$PWD HUMOS_SIM_CACHE_DIR=/tmp/bodies PYTHONUNBUFFERED=1 MUJOCO_GL=disable
python3 -c "from humos_sim.cli import main; main()" train --out /tmp/run --resume --device "${DEVICE:-cuda}" \
  --time-limit "${TRAIN_MIN:-8}" 2>&1 | grep -v Warning | tr '\r' '\n' | tail -40 > "$OUT/train.log"
cp /tmp/run/model.pt /tmp/run/metrics.csv /tmp/run/config.json "$OUT/"
tail -5 "$OUT/train.log"
