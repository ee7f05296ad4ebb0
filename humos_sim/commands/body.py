"""``humos-sim body``: build an identity's body and print its figures and mass model."""

from __future__ import annotations

import trimesh

from humos_sim.body.model import RESOLUTIONS, Body
from humos_sim.commands._common import add_identity_argument, print_json
from humos_sim.errors import InputError
from humos_sim.io import atomic_write_bytes
from humos_sim.skeleton import JOINT_NAMES


def add_arguments(parser) -> None:
    add_identity_argument(parser)
    parser.add_argument("--resolution", choices=RESOLUTIONS, default=RESOLUTIONS[0], help="mesh resolution")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--export", metavar="PATH.ply", help="write the rest mesh (PLY, OBJ or STL)")


def body_summary(body: Body) -> dict:
    """The JSON figures of a body (height, mass, volume, segments, rest joints)."""
    return {
        "identity": body.identity.to_dict(),
        "height_m": body.height,
        "mass_kg": body.total_mass,
        "volume_m3": body.volume,
        "segments": {
            name: {
                "mass_kg": float(body.segment_mass[i]),
                "com_m": body.segment_com[i].tolist(),
                "inertia_kgm2": body.segment_inertia[i].tolist(),
            }
            for i, name in enumerate(JOINT_NAMES)
        },
        "rest_joints_m": body.rest_joints.tolist(),
    }


def export_mesh(body: Body, path: str) -> None:
    suffix = path.rsplit(".", 1)[-1].lower() if "." in path else ""
    if suffix not in ("ply", "obj", "stl"):
        raise InputError(f"--export: expected a .ply, .obj or .stl path, got {path!r}")
    mesh = trimesh.Trimesh(body.rest_vertices.numpy(), body.faces.numpy(), process=False)
    atomic_write_bytes(path, mesh.export(file_type=suffix))


def run(args) -> int:
    from humos_sim.body import Identity, load_body  # noqa: PLC0415

    identity = Identity.parse(args.identity)
    body = load_body(identity, args.resolution)
    summary = body_summary(body)
    if args.export:
        export_mesh(body, args.export)
    if args.json:
        print_json(summary)
    else:
        print(f"identity {identity.label}: height {body.height:.3f} m, mass {body.total_mass:.1f} kg, "
              f"volume {body.volume * 1e3:.1f} l, {body.num_vertices} vertices")
        for name, seg in summary["segments"].items():
            print(f"  {name:<11} {seg['mass_kg']:7.3f} kg  {100 * seg['mass_kg'] / body.total_mass:5.2f} %")
        if args.export:
            print(f"mesh written to {args.export}")
    return 0
