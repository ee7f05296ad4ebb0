"""``humos-sim train``: train the HUMOS c-VAE (HUMOS §3.2-3.5) into a run directory.

Examples::

    humos-sim train --config demo-small --out runs/demo --device cuda --time-limit 9
    humos-sim train --out runs/demo --resume --time-limit 9          # next session
    humos-sim train --config cycle+physics+dyn,zmp=humos --set mesh=low --out runs/abl
    torchrun --nproc-per-node 2 -m humos_sim.cli train --config published --out runs/pub
    humos-sim train --list-configs

With ``--resume`` and no ``--config`` the run's own ``config.json`` is used; ``--steps`` is the
run's total (a resumed run with the same ``--steps`` ends where an uninterrupted one would).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from humos_sim.errors import InputError
from humos_sim.model.config import ALIASES, HumosConfig, get_config
from humos_sim.options import add_flags, add_set_argument, from_args
from humos_sim.train.loop import RunOptions

FLAGS = {"steps": "--steps", "device": "--device", "resume": "--resume", "seed": "--seed",
         "deterministic": "--deterministic", "progress": "--no-progress"}
"""RunOptions field -> its flag (the config's fields: ``--config`` modifiers and ``--set``)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None,
                        help="preset NAME[,KEY=VALUE...] or a config .json (default: cycle+physics+dyn, "
                             "or the run's config.json with --resume); see --list-configs")
    add_set_argument(parser, HumosConfig, covered=["name"], aliases=ALIASES)
    parser.add_argument("--out", type=Path, help="run directory (checkpoints, model.pt, metrics.csv)")
    add_flags(parser, RunOptions, FLAGS)
    parser.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                        help="stop with a checkpoint after this many minutes (resume later)")
    parser.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    parser.add_argument("--prepare-only", action="store_true",
                        help="build the training clips and the target bodies (filling the body cache, "
                             "$HUMOS_SIM_CACHE_DIR) on the CPU, then exit: a GPU machine then needs no anny")
    parser.add_argument("--list-configs", action="store_true", help="list the named configs and exit")


def _resolve_config(args):
    run_config = None if args.out is None else Path(args.out) / "config.json"
    if args.config is None and args.resume and run_config is not None and run_config.is_file():
        try:
            base = HumosConfig.from_dict(json.loads(run_config.read_text()))
        except json.JSONDecodeError as exc:
            raise InputError(f"{run_config}: not valid JSON ({exc})") from None
        return base.with_overrides(args.overrides)
    return get_config(args.config or "cycle+physics+dyn", args.overrides)


def run(args: argparse.Namespace) -> int:
    from humos_sim.model.config import PRESETS, describe  # noqa: PLC0415

    if args.list_configs:
        for name, make in PRESETS.items():
            config = make()
            print(f"{name:20s} {config.model.latent_dim:4d} wide, {config.model.encoder_layers}+"
                  f"{config.model.decoder_layers} layers; weights cycle {config.loss.cycle:g} physics "
                  f"{config.loss.physics:g} dyn {config.loss.dyn:g}; mesh {config.loss.mesh}; "
                  f"body {config.loss.body_model}; data {config.data.source}")
        return 0
    config = _resolve_config(args)
    if args.print_config:
        print(describe(config))
        return 0
    base = RunOptions(out_dir=Path(args.out or "."),
                      time_limit_s=None if args.time_limit is None else 60.0 * args.time_limit)
    options = from_args(base, args, FLAGS, named={"time_limit_s": "--time-limit"}, use_set=False)  # --set: config

    import logging  # noqa: PLC0415

    from humos_sim.train.loop import prepare, train  # noqa: PLC0415

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.prepare_only:
        print(prepare(config, seed=options.seed))
        return 0
    if args.out is None:
        raise InputError("--out: a run directory is required")
    result = train(config, options)
    if result.model_file is not None and _is_main_process():
        print(f"step {result.step}: checkpoint {result.checkpoint}, model {result.model_file}")
    return 0


def _is_main_process() -> bool:
    return os.environ.get("RANK", "0") == "0"
