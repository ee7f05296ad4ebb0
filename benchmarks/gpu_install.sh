#!/usr/bin/env bash
# Sourced by the second GPU call (benchmarks/gpu_call2.sh, benchmarks/gpu_projection.sh; carry
# .gpucarry/c2, right after benchmarks/gpu_call1.sh on the same warm machine): assembles warp-lang
# from its two parts, installs MuJoCo + MuJoCo Warp under /tmp/site, restores warp's CUDA kernel
# cache from .gpucarry/c2/warpcache.tar.xz when that exists, and exports the environment the
# benchmarks run in. Defines `return_warpcache`, which writes the cache (binaries and metadata, no
# sources) to $OUT/warpcache.tar.xz when it compresses to WARPCACHE_MAX_BYTES or less, so that
# later calls load the kernels instead of compiling them again.
OUT="${OUT:-gpu_out}"
mkdir -p "$OUT"
REPO=$PWD
cp .gpucarry/c2/* /tmp/pkg/ || exit 1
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

return_warpcache() {
  # what a later call can carry beside c2's ~46 MB and the ~11 MB repository, under its 64 MiB
  local max=${WARPCACHE_MAX_BYTES:-10000000} size
  [ -d /tmp/warpcache ] || return 0
  tar -C /tmp/warpcache --exclude='*.cu' --exclude='*.cpp' -cf - . | xz -T0 -6 > /tmp/warpcache.tar.xz
  size=$(stat -c %s /tmp/warpcache.tar.xz)
  echo "kernel cache: $(du -sb /tmp/warpcache | cut -f1) bytes, $size compressed (limit $max)"
  [ "$size" -le "$max" ] && cp /tmp/warpcache.tar.xz "$OUT/"
  return 0
}
