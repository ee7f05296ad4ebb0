"""``humos-sim retarget``: a motion as performed by another body, with a trained c-VAE.

Encodes MOTION with its source identity and decodes it with the target identity (HUMOS Fig. 2);
writes a humos-sim Motion ``.npz`` at the model's frame rate (20 fps)::

    humos-sim retarget deepmimic:walk --identity heavy-male -o walk-heavy.npz
    humos-sim retarget walk.npz --source-identity adult-female --identity "height=0.9" \\
        --checkpoint runs/demo/model.pt -o out.npz
"""

from __future__ import annotations

import argparse
from pathlib import Path

from humos_sim.commands._common import MOTION_HELP


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("motion", metavar="MOTION", help=MOTION_HELP)
    parser.add_argument("--identity", required=True, metavar="ID",
                        help="target identity: preset, key=value phenotypes or a .json file")
    parser.add_argument("--source-identity", metavar="ID", default=None,
                        help="who performed MOTION (default: the motion's own, else adult-male)")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="a run's model.pt (default: $HUMOS_SIM_CHECKPOINT or the demo model)")
    parser.add_argument("-o", "--output", type=Path, required=True, help="output .npz")
    parser.add_argument("--sample", action="store_true", help="sample z instead of using the mean μ")
    parser.add_argument("--seed", type=int, default=0, help="seed of --sample")
    parser.add_argument("--window", type=int, default=None,
                        help="frames per encoder pass (default: the training clip length; 0 = whole motion)")
    parser.add_argument("--overlap", type=int, default=None,
                        help="frames shared by consecutive windows, cross-faded (default: a quarter of --window)")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))


def run(args: argparse.Namespace) -> int:
    import torch  # noqa: PLC0415

    from humos_sim.body.identity import Identity  # noqa: PLC0415
    from humos_sim.commands.sample import check_device, check_output  # noqa: PLC0415
    from humos_sim.data import load_motion  # noqa: PLC0415
    from humos_sim.model.inference import load_model, retarget  # noqa: PLC0415

    check_output(args.output)
    check_device(args.device)
    target = Identity.parse(args.identity)
    source = None if args.source_identity is None else Identity.parse(args.source_identity)
    motion = load_motion(args.motion)
    model, config, step = load_model(args.checkpoint, args.device)
    torch.manual_seed(args.seed)
    out = retarget(model, config, motion, target, source, sample=args.sample, window=args.window,
                   overlap=args.overlap)
    out.save(args.output)
    print(f"{out.name}: {out.num_frames} frames at {out.fps:g} fps -> {args.output} (model step {step})")
    return 0
