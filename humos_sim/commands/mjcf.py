"""``humos-sim mjcf``: write the shape-scaled MuJoCo humanoid of an identity."""

from __future__ import annotations

from humos_sim.commands._common import add_identity_argument
from humos_sim.options import add_flags, add_set_argument, from_args
from mjcf.options import HumanoidOptions

FLAGS = {"mocap_root": "--assist", "self_collision": "--self-collision"}
"""HumanoidOptions field -> its flag (``--set`` reaches the others, e.g. ``timestep=0.001``)."""


def add_arguments(parser) -> None:
    add_identity_argument(parser)
    parser.add_argument("-o", "--output", required=True, help="output MJCF path (e.g. out/humanoid.xml)")
    add_flags(parser, HumanoidOptions, FLAGS)
    add_set_argument(parser, HumanoidOptions, covered=FLAGS)


def run(args) -> int:
    from humos_sim.body import Identity, load_body  # noqa: PLC0415
    from mjcf.humanoid import write_humanoid  # noqa: PLC0415

    options = from_args(HumanoidOptions(), args, FLAGS)
    body = load_body(Identity.parse(args.identity))
    write_humanoid(body, args.output, options)
    print(f"wrote {args.output} ({body.identity.label}: {body.total_mass:.1f} kg, {body.height:.2f} m); "
          f"view with: python -m mujoco.viewer --mjcf {args.output}")
    return 0
