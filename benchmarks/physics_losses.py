"""Forward + backward time of the four physics losses against the memory-bandwidth bound.

For each device and mesh resolution this times ``physics_losses`` (penetrate, float,
slide, dynamic stability with ZMP and CoP) plus ``backward()`` on a batch of random
vertex tensors of the real shapes, and compares it with the time the bytes it must touch
take at the memory bandwidth:

- bytes it must touch: the vertex tensor read once in the forward pass, read once more
  in the backward pass (the gradients of the ZMP and CoP depend on the positions) and its
  gradient written once: 3 x B x T x V x 3 x itemsize, plus the (small) joints likewise;
- bound = those bytes / peak bandwidth (``--peak-tbps``, default from the device name:
  H100 SXM 3.35 TB/s, H200 4.8 TB/s, NVIDIA data sheets) and / the achievable bandwidth
  measured here with a device-to-device copy of a tensor of the vertex tensor's size
  (at least 256 MiB).

Usage::

    python benchmarks/physics_losses.py --devices cuda          # 60 x 200 frames, all configs
    python benchmarks/physics_losses.py --devices cpu --batch 4 --modes eager

Modes: ``eager`` (the torch code), ``fused`` (eager, with the lowest height and CoP in the
Triton kernels of ``humos_sim.physics.fused``: one read of the vertices forward, one read
and one gradient write backward), ``compiled`` (``torch.compile`` of the torch code).
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time

import torch

from humos_sim.constants import LEARNING_FPS
from humos_sim.physics import physics_losses
from humos_sim.physics.fused import triton_available
from humos_sim.skeleton import NUM_JOINTS

VERTICES = {"full": 13_718, "low": 1_229}  # anny full mesh / notoes_collapse10pc (docs/design.md)
SEGMENT_POINTS = 132  # 22 segments x 6 mass points (docs/design.md, body model)
# Peak HBM bandwidth in TB/s by device-name substring: NVIDIA H100 SXM5 and H200 data sheets.
PEAK_TBPS = {"H200": 4.8, "H100": 3.35}
DTYPES = {"float32": torch.float32, "float64": torch.float64, "bfloat16": torch.bfloat16}


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(fn, device: torch.device, *, warmup: int, repeats: int) -> list[float]:
    """Wall-clock seconds of ``fn()`` over ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    synchronize(device)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        synchronize(device)
        times.append(time.perf_counter() - start)
    return times


def random_inputs(batch, frames, vertices, zmp_points, dtype, device, seed=0):
    """Vertices spread over a body-sized box touching the ground, joints, ZMP mass model."""
    gen = torch.Generator(device="cpu").manual_seed(seed)
    scale = torch.tensor([0.5, 0.4, 1.8])
    verts = torch.rand(batch, frames, vertices, 3, generator=gen) * scale
    verts = verts - torch.tensor([0.0, 0.0, 0.02])
    joints = torch.rand(batch, frames, NUM_JOINTS, 3, generator=gen) * scale
    verts = verts.to(device=device, dtype=dtype).requires_grad_()
    joints = joints.to(device=device, dtype=dtype).requires_grad_()
    if zmp_points == "vertices":
        points, masses = verts, torch.rand(vertices, generator=gen) * 0.01
    else:
        points = torch.rand(batch, frames, SEGMENT_POINTS, 3, generator=gen) * scale
        points = points.to(device, dtype).requires_grad_()
        masses = torch.rand(SEGMENT_POINTS, generator=gen)
    return verts, joints, points, masses.to(device=device, dtype=dtype)


COPY_MIN_BYTES = 256 * 2**20  # ours: smaller copies measure caches and launch overhead


def copy_bandwidth(nbytes: int, device: torch.device, *, repeats: int) -> float:
    """Achievable bandwidth (bytes/s) of a device-to-device copy of ``nbytes`` (at least
    COPY_MIN_BYTES)."""
    nbytes = max(nbytes, COPY_MIN_BYTES)
    src = torch.empty(nbytes // 4, dtype=torch.float32, device=device).uniform_()
    dst = torch.empty_like(src)
    times = timed(lambda: dst.copy_(src), device, warmup=2, repeats=repeats)
    return 2 * src.numel() * 4 / statistics.median(times)


def peak_bandwidth(device: torch.device, override_tbps: float | None) -> float | None:
    """Peak bandwidth in bytes/s: the override, else the data-sheet figure by GPU name."""
    if override_tbps is not None:
        return override_tbps * 1e12
    if device.type != "cuda":
        return None
    name = torch.cuda.get_device_name(device)
    return next((tbps * 1e12 for key, tbps in PEAK_TBPS.items() if key in name), None)


def bench_one(args, device: torch.device, resolution: str, zmp_points: str, mode: str) -> dict:
    """Time fwd+bwd of all losses for one configuration; returns the figures."""
    dtype = DTYPES[args.dtype]
    verts, joints, points, masses = random_inputs(
        args.batch, args.frames, VERTICES[resolution], zmp_points, dtype, device
    )
    losses = functools.partial(physics_losses, fused=mode in ("fused", "compiled+fused"))
    if mode.startswith("compiled"):
        losses = torch.compile(losses)

    def step():
        for tensor in (verts, joints, points):
            tensor.grad = None
        out = losses(verts, joints, LEARNING_FPS, points=points, masses=masses)
        sum(out.values()).backward()

    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    times = timed(step, device, warmup=args.warmup, repeats=args.repeats)
    itemsize = verts.element_size()
    touched = 3 * (verts.numel() + joints.numel()) * itemsize
    if zmp_points == "segments":
        touched += 3 * points.numel() * itemsize
    copy_bw = copy_bandwidth(verts.numel() * itemsize, device, repeats=args.repeats)
    peak_bw = peak_bandwidth(device, args.peak_tbps)
    median = statistics.median(times)
    return {
        "device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
        "config": f"{resolution} zmp={zmp_points} {mode}",
        "shape": tuple(verts.shape),
        "median_s": median,
        "min_s": min(times),
        "touched_bytes": touched,
        "copy_bw": copy_bw,
        "peak_bw": peak_bw,
        "peak_mem": torch.cuda.max_memory_allocated(device) if device.type == "cuda" else None,
    }


def report(r: dict) -> str:
    gb = r["touched_bytes"] / 1e9
    lines = [
        f"{r['device']} {r['config']} verts{list(r['shape'])}: fwd+bwd median "
        f"{r['median_s'] * 1e3:.2f} ms (min {r['min_s'] * 1e3:.2f} ms)",
        f"  bytes it must touch {gb:.3f} GB; d2d copy {r['copy_bw'] / 1e9:.1f} GB/s -> bound "
        f"{r['touched_bytes'] / r['copy_bw'] * 1e3:.2f} ms, ratio "
        f"{r['median_s'] / (r['touched_bytes'] / r['copy_bw']):.1f}x",
    ]
    if r["peak_bw"]:
        bound = r["touched_bytes"] / r["peak_bw"]
        lines.append(
            f"  peak {r['peak_bw'] / 1e12:.2f} TB/s -> bound {bound * 1e3:.2f} ms, "
            f"ratio {r['median_s'] / bound:.1f}x (goal on GPU: <= 3x)"
        )
    if r["peak_mem"] is not None:
        lines.append(f"  peak device memory {r['peak_mem'] / 1e9:.2f} GB")
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=60, help="motions per batch")
    parser.add_argument("--frames", type=int, default=200, help="frames per motion")
    parser.add_argument("--resolutions", default="full,low", help="comma list of full,low")
    parser.add_argument("--devices", default="cpu,cuda", help="comma list; cuda skipped if absent")
    parser.add_argument("--dtype", default="float32", choices=sorted(DTYPES))
    parser.add_argument(
        "--zmp-points",
        default="vertices,segments",
        help="comma list: ZMP over the mesh vertices (HUMOS §3.4) and/or the 132 segment "
        "mass points (docs/design.md: the same rigid-body ZMP, far cheaper)",
    )
    parser.add_argument(
        "--modes",
        default="eager,fused,compiled+fused,compiled",
        help="comma list of eager, fused (eager with the Triton kernels of "
        "humos_sim.physics.fused; CUDA only), compiled+fused (torch.compile around those "
        "kernels), compiled (torch.compile of the torch code)",
    )
    parser.add_argument("--peak-tbps", type=float, default=None, help="peak bandwidth, TB/s")
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    for name in args.devices.split(","):
        if name == "cuda" and not torch.cuda.is_available():
            print("cuda: not available, skipped")
            continue
        device = torch.device(name)
        for resolution in args.resolutions.split(","):
            for zmp_points in args.zmp_points.split(","):
                for mode in args.modes.split(","):
                    if "fused" in mode and not (device.type == "cuda" and triton_available()):
                        print(f"{name} {resolution} zmp={zmp_points} {mode}: needs CUDA and triton, skipped")
                        continue
                    result = bench_one(args, device, resolution, zmp_points, mode)
                    print(report(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
