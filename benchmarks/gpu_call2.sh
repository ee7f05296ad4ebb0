#!/usr/bin/env bash
# GPU call 2 of 2 (carry .gpucarry/c2; right after benchmarks/gpu_call1.sh on the same warm
# machine): installs MuJoCo + MuJoCo Warp (benchmarks/gpu_install.sh), runs the gpu-marked tests,
# then benchmarks/tracking_gpu.py (or $BENCH) with the given arguments. Results in $OUT, with
# warp's kernel cache as $OUT/warpcache.tar.xz for later calls (benchmarks/gpu_install.sh).
set -uo pipefail
# shellcheck source=benchmarks/gpu_install.sh
source benchmarks/gpu_install.sh
T0=$(date +%s)
# shellcheck disable=SC2086  # TEST_PATHS: a space-separated list
timeout "${TEST_S:-200}" python3 -m pytest ${TEST_PATHS:-humos_sim/physics tracking/warp/backend_test.py} -q -rs -p no:cacheprovider -m gpu 2>&1 | tee "$OUT/tests.log"
LEFT=$(( ${BENCH_UNTIL_S:-500} - ($(date +%s) - T0) ))
BENCH=${BENCH:-benchmarks/tracking_gpu.py}  # or benchmarks/projection_gpu.py
timeout "$LEFT" python3 "$BENCH" "$@" 2>&1 | grep -v Warning | tee "$OUT/$(basename "$BENCH" .py).log"
RC=$?
return_warpcache
exit "$RC"
