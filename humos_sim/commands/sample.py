"""``humos-sim sample``: motions of an identity decoded from z ~ N(0, I) (HUMOS §3.5)::

    humos-sim sample --identity tall-male -o tall.npz
    humos-sim sample --identity "gender=1,height=0.2" --frames 100 --count 4 -o out.npz   # out-0.npz ...
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from humos_sim.errors import InputError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--identity", required=True, metavar="ID",
                        help="preset, key=value phenotypes or a .json file")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="a run's model.pt (default: $HUMOS_SIM_CHECKPOINT or the demo model)")
    parser.add_argument("-o", "--output", type=Path, required=True,
                        help="output .npz (with --count > 1: NAME-0.npz, NAME-1.npz, ...)")
    parser.add_argument("--frames", type=int, default=None, help="frames (default: the training clip length)")
    parser.add_argument("--count", type=int, default=1, help="number of motions")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))


def check_output(path: Path) -> None:
    """Outputs are humos-sim Motion archives."""
    if Path(path).suffix != ".npz":
        raise InputError(f"-o/--output {str(path)!r}: expected a .npz path")


def check_device(device: str) -> None:
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: no CUDA device is available")


def output_paths(path: Path, count: int) -> list[Path]:
    path = Path(path)
    if count == 1:
        return [path]
    return [path.with_name(f"{path.stem}-{i}{path.suffix}") for i in range(count)]


def run(args: argparse.Namespace) -> int:
    from humos_sim.body.identity import Identity  # noqa: PLC0415
    from humos_sim.model.inference import load_model, sample  # noqa: PLC0415

    check_output(args.output)
    check_device(args.device)
    if args.count < 1:
        raise InputError(f"--count: expected at least 1, got {args.count}")
    identity = Identity.parse(args.identity)
    model, config, step = load_model(args.checkpoint, args.device)
    motions = sample(model, config, identity, args.frames, seed=args.seed, count=args.count)
    for motion, path in zip(motions, output_paths(args.output, args.count)):
        motion.save(path)
        print(f"{motion.name}: {motion.num_frames} frames at {motion.fps:g} fps -> {path} (model step {step})")
    return 0
