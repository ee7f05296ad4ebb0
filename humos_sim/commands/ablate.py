"""``humos-sim ablate``: train (or load) each ablation config and evaluate them into Tab. 3.

Each config trains into ``OUT/train/<config>/`` (resumed when checkpoints exist there; loaded
when its ``model.pt`` exists and ``--retrain`` is off), then every model is evaluated with the
same motions and identities (``eval.runner``) into ``OUT/eval`` with Tab. 3 in ``tables.md``.
"""

from __future__ import annotations

from humos_sim.model.config import ALIASES, HumosConfig
from humos_sim.options import add_flags, add_set_argument
from humos_sim.train.loop import RunOptions

DEFAULT_CONFIGS = "cycle;cycle+physics;cycle+physics+dyn"
DEFAULT_MOTIONS = "deepmimic:walk,deepmimic:run,deepmimic:jump"
DEFAULT_IDENTITIES = "adult-female,heavy-male,short-female"


def add_arguments(parser) -> None:
    parser.add_argument("--configs", default=DEFAULT_CONFIGS,
                        help=f"';'-separated configs NAME[,KEY=VALUE...] (default {DEFAULT_CONFIGS!r})")
    add_set_argument(parser, HumosConfig, covered=["name"], aliases=ALIASES)  # applied to every config
    parser.add_argument("--out", required=True, help="output folder (train/ and eval/ under it)")
    parser.add_argument("--steps", type=int, default=None, help="training steps per config")
    parser.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                        help="training wall time per config (resume later)")
    add_flags(parser, RunOptions, {"device": "--device"})
    parser.add_argument("--retrain", action="store_true", help="delete and retrain existing runs")
    parser.add_argument("--motions", default=DEFAULT_MOTIONS, help="motions to evaluate on")
    parser.add_argument("--identities", default=DEFAULT_IDENTITIES, help="target identities")
    parser.add_argument("--max-seconds", type=float, default=3.0, help="truncate motions (s)")
    parser.add_argument("--no-sim", action="store_true", help="skip PD tracking in the evaluation")


def config_dir_name(spec: str) -> str:
    """A folder name for a config spec (``cycle+physics+dyn,zmp=humos`` -> ``cycle+physics+dyn_zmp-humos``)."""
    return spec.replace(",", "_").replace("=", "-").replace("/", "-")


def run(args) -> int:
    import shutil  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    from eval.report import write_report  # noqa: PLC0415
    from eval.runner import EvalConfig, run_evaluation  # noqa: PLC0415
    from humos_sim.commands.evaluate import split_specs  # noqa: PLC0415
    from humos_sim.errors import InputError  # noqa: PLC0415
    from humos_sim.model.config import get_config  # noqa: PLC0415
    from humos_sim.model.weights import read_model_file  # noqa: PLC0415
    from humos_sim.train.loop import train  # noqa: PLC0415

    specs = [s.strip() for s in args.configs.split(";") if s.strip()]
    if not specs:
        raise InputError("--configs: expected at least one config")
    out = Path(args.out)
    methods = []
    for spec in specs:
        config = get_config(spec, args.overrides)
        run_dir = out / "train" / config_dir_name(spec)
        model_file = run_dir / "model.pt"
        if args.retrain and run_dir.exists():
            shutil.rmtree(run_dir)
        target = args.steps or config.train.steps
        if not model_file.is_file() or read_model_file(model_file)["step"] < target:  # new or unfinished
            train(config, RunOptions(out_dir=run_dir, steps=args.steps, device=args.device,
                                     resume=any(run_dir.glob("ckpt-*.pt")), progress=True,
                                     time_limit_s=None if args.time_limit is None else 60.0 * args.time_limit))
        methods.append(f"humos:{model_file}")
    config = EvalConfig(motions=split_specs(args.motions), identities=split_specs(args.identities),
                        methods=tuple(methods), max_seconds=args.max_seconds,
                        simulate=not args.no_sim).validate()
    run_evaluation(config, out / "eval")
    print((out / "eval" / "tables.md").read_text())
    print(f"report: {write_report(out / 'eval', 'humos-sim ablations')}")
    return 0
