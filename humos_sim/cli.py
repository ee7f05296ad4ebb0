"""The ``humos-sim`` command: the one place where all stages are wired together.

Each subcommand lives in ``humos_sim/commands/<name>.py`` with ``add_arguments(parser)``
and ``run(args) -> int``; modules are imported only when their subcommand runs, so
``humos-sim --help`` stays fast and lower stages load lazily.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys

from humos_sim.commands._common import json_stdout
from humos_sim.errors import InputError

COMMANDS: dict[str, str] = {
    "demo": "run the end-to-end demo on the embedded data",
    "body": "build a body for an identity: figures, mass model, mesh export",
    "motion": "inspect and convert motions",
    "metrics": "kinematic physics metrics of a motion on a body",
    "mjcf": "write the shape-scaled MuJoCo humanoid of an identity",
    "track": "PD-track motions with the identity's humanoid in MuJoCo",
    "project": "project motions onto what the identity's humanoid performs unassisted (sampling search)",
    "crosscheck": "analytic ZMP/CoP vs inverse dynamics vs simulated contacts",
    "train": "train the HUMOS c-VAE",
    "retarget": "retarget a motion to a target identity with a checkpoint",
    "sample": "sample motions for an identity from a checkpoint",
    "evaluate": "evaluate methods over motions x identities into tables",
    "check": "plausibility verdict of motions on a body, with the reasons",
    "ablate": "train/evaluate the ablation configs into Tab. 3",
}


def _command_module(name: str):
    return importlib.import_module(f"humos_sim.commands.{name}")


def available_commands() -> dict[str, str]:
    """Subcommands whose module exists in this installation."""
    found = {}
    for name, text in COMMANDS.items():
        if importlib.util.find_spec(f"humos_sim.commands.{name}") is not None:
            found[name] = text
    return found


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="humos-sim", description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("--smpl-model-dir", metavar="DIR", default=None,
                        help="folder with SMPL/SMPL-H model files for smpl identities (optional extra; "
                        "also $HUMOS_SIM_SMPL_DIR)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    wanted = next((a for i, a in enumerate(argv)
                   if not a.startswith("-") and (i == 0 or argv[i - 1] != "--smpl-model-dir")), None)
    for name, text in available_commands().items():
        p = sub.add_parser(name, help=text, description=text)
        # Only the chosen subcommand's module is imported (lazy loading of stages).
        if name == wanted:
            _command_module(name).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # Offscreen rendering (track --video, the demo's GIF) needs a headless GL backend chosen before
    # mujoco is first imported, which a subcommand's module may do; EGL works on CPU (Mesa) and NVIDIA.
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        if args.smpl_model_dir is not None:
            from humos_sim.body.smpl_backend import MODEL_DIR_ENV, set_model_dir  # noqa: PLC0415 (lazy: only with the option)

            set_model_dir(args.smpl_model_dir)  # checks the folder (InputError)
            os.environ[MODEL_DIR_ENV] = str(args.smpl_model_dir)  # for worker processes
        with json_stdout() if getattr(args, "json", False) else contextlib.nullcontext():
            return int(_command_module(args.command).run(args) or 0)
    except InputError as exc:
        print(f"humos-sim {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
