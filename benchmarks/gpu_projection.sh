#!/usr/bin/env bash
# GPU call 2 for the physics projection (docs/projection.md, "GPU"; carry .gpucarry/c2, right after
# `TORCH_BENCH=0 bash benchmarks/gpu_call1.sh` carrying .gpucarry/c1 on the same warm machine).
# Installs MuJoCo + MuJoCo Warp (benchmarks/gpu_install.sh), then, each bounded by a deadline in
# seconds from the start of the tests:
#   1. the gpu-marked tests of tracking/warp (TEST_S, default 120; 0 skips them);
#   2. benchmarks/projection_gpu.py --plant: the 14 upright clips x 5 bodies = 70 items in one
#      batch, cut to PG_MAX seconds (default 1.0), until PG_UNTIL (default 330);
#   3. the 14 planted clips on their source bodies at full length with BIG samples (default 256),
#      until ALL_S (default 585), skipped when less than 60 s is left.
# Writes tests.log, projection_gpu.{log,json}, projection_gpu_<BIG>.{log,json} and warp's kernel
# cache (warpcache.tar.xz) to $OUT. A step cut by its deadline leaves its log but no JSON.
set -uo pipefail
# shellcheck source=benchmarks/gpu_install.sh
source benchmarks/gpu_install.sh
T0=$(date +%s)
left() { echo $(( $1 - ($(date +%s) - T0) )); }
# (`timeout 0` would mean no deadline: TEST_S=0 skips the tests, a step whose deadline has passed is skipped)
if [ "${TEST_S:-120}" -gt 0 ]; then
  timeout "${TEST_S:-120}" python3 -m pytest tracking/warp -q -rs -p no:cacheprovider -m gpu 2>&1 | tee "$OUT/tests.log"
fi
if [ "$(left "${PG_UNTIL:-330}")" -gt 0 ]; then
  timeout "$(left "${PG_UNTIL:-330}")" python3 benchmarks/projection_gpu.py --plant --max-seconds "${PG_MAX:-1.0}" \
    --json "$OUT/projection_gpu.json" 2>&1 | grep -v Warning | tee "$OUT/projection_gpu.log"
fi
BIG=${BIG:-256}
if [ "$(left "${ALL_S:-585}")" -ge 60 ]; then
  timeout "$(left "${ALL_S:-585}")" python3 benchmarks/projection_gpu.py --plant --identities source --samples "$BIG" \
    --json "$OUT/projection_gpu_$BIG.json" 2>&1 | grep -v Warning | tee "$OUT/projection_gpu_$BIG.log"
fi
return_warpcache
