#!/usr/bin/env bash
# GPU call 1 of 2 (carry .gpucarry/c1, made by benchmarks/gpu_carry.sh): stages warp part 1 and
# mujoco_core in /tmp/pkg for call 2 (which must follow within the machine's warm time), unpacks
# the body cache, then runs the torch-only benchmarks (benchmarks/gpu_torch_benchmarks.sh; skipped
# with TORCH_BENCH=0, as before benchmarks/gpu_projection.sh).
set -u
mkdir -p /tmp/pkg /tmp/bodies
cp .gpucarry/c1/warp.so.xz.part.00 .gpucarry/c1/mujoco_core-*.whl /tmp/pkg/
tar -C /tmp/bodies -xJf .gpucarry/c1/bodies.tar.xz
[ "${TORCH_BENCH:-1}" = 0 ] || HUMOS_SIM_CACHE_DIR=/tmp/bodies bash benchmarks/gpu_torch_benchmarks.sh
