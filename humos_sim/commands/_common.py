"""Helpers shared by the CLI subcommands."""

from __future__ import annotations

import contextlib
import json
import re
import sys
from collections.abc import Iterator

# What a MOTION argument may be (``humos_sim.data.load_motion``).
MOTION_HELP = "deepmimic:<clip>, a .npz (ours or AMASS), a DeepMimic .txt, a .bvh or a .npy of joint positions"
FALL_RULE_FLAGS = {"contact_rule": "--contact-rule"}
"""TrackConfig fall-rule field -> its flag, shared by track, project and check (docs/design.md "Falls")."""


def add_identity_argument(parser, required: bool = True, default: str | None = None) -> None:
    parser.add_argument(
        "--identity", required=required and default is None, default=default,
        help="preset name (adult-male, adult-female, tall-male, ...), key=value phenotypes "
        "(gender=0,age=0.667,muscle=0.5,weight=0.5,height=0.38,proportions=0.5) or a JSON file",
    )


def add_plant_argument(parser) -> None:
    parser.add_argument("--plant", action="store_true",
                        help="fit the motion to the body's feet first (ground per clip, planted feet on the floor: "
                             "humos_sim.data.contact.plant_feet, docs/plausibility.md)")


_json_stream = None  # the real stdout while ``json_stdout`` is active


@contextlib.contextmanager
def json_stdout() -> Iterator[None]:
    """Keep stdout for ``print_json`` alone: whatever else is printed meanwhile goes to stderr
    (warp prints its start-up banner and kernel-cache lines to stdout when it first loads)."""
    global _json_stream  # noqa: PLW0603
    _json_stream = sys.stdout
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        _json_stream = None


def print_json(obj) -> None:
    print(json.dumps(obj, indent=2), file=_json_stream or sys.stdout)


def item_stem(index: int, name: str) -> str:
    """File stem of item ``index`` of a ``track`` or ``project`` run: its number and its motion
    name with safe characters."""
    safe = re.sub(r"[^A-Za-z0-9._+-]+", "_", name).strip("_") or "motion"
    return f"{index:02d}_{safe}"


def print_item_lines(items, detail) -> None:
    """One line per item of a ``track`` or ``project`` summary: ok / FAIL, the motion, its MPJPE,
    ``detail(item)`` (str) and the failure reason, if any."""
    for item in items:
        status = "ok  " if item["success"] else "FAIL"
        mpjpe = "n/a" if item["mpjpe_mm"] is None else f"{item['mpjpe_mm']:.1f} mm"
        print(f"{status} {item['motion']}: MPJPE {mpjpe}, {detail(item)}"
              + (f"; {item['failure_reason']}" if item["failure_reason"] else ""))
