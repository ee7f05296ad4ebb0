#!/usr/bin/env bash
# Builds the two folders that carry MuJoCo, MuJoCo Warp and warp-lang to a GPU machine with no
# internet and a 64 MiB limit per call (docs/gpu.md, "A machine without internet"):
#   .gpucarry/c1: warp.so (xz) part 1, mujoco_core, the body cache     -> benchmarks/gpu_call1.sh
#   .gpucarry/c2: warp.so part 2, warp's Python files, the other wheels -> benchmarks/gpu_call2.sh
# Needs .whl/ with the Python 3.12 wheels of docs/gpu.md and .bodycache/ filled by
# `HUMOS_SIM_CACHE_DIR=.bodycache humos-sim train --config demo-small --prepare-only` (and the
# published config's, for its train-step benchmark). A warpcache.tar.xz that gpu_call2.sh returned
# (WARPCACHE=path) joins c2: its kernels then load instead of compiling. Keep both folders git-ignored.
set -euo pipefail
WHEELS=${WHEELS:-.whl}
CARRY=${CARRY:-.gpucarry}
PART_BYTES=40000000  # two calls of < 64 MiB each with the ~10 MB repository
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
rm -rf "$CARRY/c1" "$CARRY/c2"
mkdir -p "$CARRY/c1" "$CARRY/c2"
unzip -q "$WHEELS"/warp_lang-*.whl 'warp/*' -d "$TMP"
xz -9 -T0 -c "$TMP/warp/bin/warp.so" > "$TMP/warp.so.xz"
split -b "$PART_BYTES" -d "$TMP/warp.so.xz" "$TMP/warp.so.xz.part."
mv "$TMP/warp.so.xz.part.00" "$CARRY/c1/"
mv "$TMP"/warp.so.xz.part.* "$CARRY/c2/"
md5sum "$TMP/warp.so.xz" | cut -d' ' -f1 > "$CARRY/c2/warp.so.xz.md5"
# warp.so travels in parts; warp-clang.so is the CPU-device compiler; examples and tests: unused.
rm -rf "$TMP/warp/bin" "$TMP/warp/examples" "$TMP/warp/tests"
tar -C "$TMP" -cJf "$CARRY/c2/warp_py.tar.xz" warp
cp "$WHEELS"/mujoco_core-*.whl "$CARRY/c1/"
tar -C .bodycache -cJf "$CARRY/c1/bodies.tar.xz" .
# mujoco-studio (the viewer, 8.7 MB) is a declared dependency that `import mujoco` does not load.
cp "$WHEELS"/mujoco-[0-9]*.whl "$WHEELS"/mujoco_warp-*.whl "$WHEELS"/pyopengl-*.whl "$WHEELS"/glfw-*.whl \
   "$CARRY/c2/"
if [ -n "${WARPCACHE:-}" ]; then cp "$WARPCACHE" "$CARRY/c2/warpcache.tar.xz"; fi
du -sb "$CARRY/c1" "$CARRY/c2"
