#!/usr/bin/env bash
# GPU call 2 of 2 (carry .gpucarry/c2; right after benchmarks/gpu_call1.sh on the same warm
# machine): assembles warp-lang and installs MuJoCo + MuJoCo Warp under /tmp/site, runs the
# gpu-marked tests, then benchmarks/tracking_gpu.py (or $BENCH) with the given arguments. Results in $OUT.
# Warp's CUDA kernel cache: restored from .gpucarry/c2/warpcache.tar.xz when that exists, and
# returned as $OUT/warpcache.tar.xz (binaries and metadata, no sources) when it fits
# WARPCACHE_MAX_BYTES, so that later calls load the kernels instead of compiling them again.
set -uo pipefail
OUT="${OUT:-gpu_out}"
mkdir -p "$OUT"
REPO=$PWD
cp .gpucarry/c2/* /tmp/pkg/
cd /tmp/pkg || exit 1
cat warp.so.xz.part.* > warp.so.xz
[ "$(md5sum warp.so.xz | cut -d' ' -f1)" = "$(cat warp.so.xz.md5)" ] || { echo "warp.so.xz: bad checksum (call 1 not on this machine?)"; exit 1; }
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site \
  mujoco-[0-9]*.whl mujoco_core-*.whl mujoco_warp-*.whl glfw-*.whl pyopengl-*.whl || exit 1
tar -C /tmp/site -xJf warp_py.tar.xz && mkdir -p /tmp/site/warp/bin
python3 -c "import lzma, shutil; shutil.copyfileobj(lzma.open('warp.so.xz'), open('/tmp/site/warp/bin/warp.so', 'wb'))" || exit 1
[ -f warpcache.tar.xz ] && mkdir -p /tmp/warpcache && tar -C /tmp/warpcache -xJf warpcache.tar.xz
cd "$REPO" || exit 1
# MUJOCO_GL=disable: mujoco's import would otherwise load PyOpenGL's EGL, absent on the GPU host
export PYTHONPATH=/tmp/site:$REPO HUMOS_SIM_CACHE_DIR=/tmp/bodies WARP_CACHE_PATH=/tmp/warpcache PYTHONUNBUFFERED=1 \
  MUJOCO_GL=disable
python3 -c "import warp as wp, mujoco, mujoco_warp; wp.init(); print('cuda devices', wp.get_cuda_device_count(), mujoco.__version__, mujoco_warp.__version__)"
T0=$(date +%s)
# shellcheck disable=SC2086  # TEST_PATHS: a space-separated list
timeout "${TEST_S:-200}" python3 -m pytest ${TEST_PATHS:-humos_sim/physics tracking/warp/backend_test.py} -q -rs -p no:cacheprovider -m gpu 2>&1 | tee "$OUT/tests.log"
LEFT=$(( ${BENCH_UNTIL_S:-500} - ($(date +%s) - T0) ))
BENCH=${BENCH:-benchmarks/tracking_gpu.py}  # or benchmarks/projection_gpu.py
timeout "$LEFT" python3 "$BENCH" "$@" 2>&1 | grep -v Warning | tee "$OUT/$(basename "$BENCH" .py).log"
RC=$?
# what a later call can carry beside c2's ~46 MB and the ~11 MB repository, under its 64 MiB
WARPCACHE_MAX_BYTES=${WARPCACHE_MAX_BYTES:-10000000}
if [ -d /tmp/warpcache ]; then
  tar -C /tmp/warpcache --exclude='*.cu' --exclude='*.cpp' -cf - . | xz -T0 -6 > /tmp/warpcache.tar.xz
  SIZE=$(stat -c %s /tmp/warpcache.tar.xz)
  echo "kernel cache: $(du -sb /tmp/warpcache | cut -f1) bytes, $SIZE compressed (limit $WARPCACHE_MAX_BYTES)"
  [ "$SIZE" -le "$WARPCACHE_MAX_BYTES" ] && cp /tmp/warpcache.tar.xz "$OUT/"
fi
exit "$RC"
