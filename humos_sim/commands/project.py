"""``humos-sim project``: project motions onto what an identity's humanoid can perform, unassisted.

A sampling search (``tracking.projection``, docs/projection.md) optimises offsets to the PD
targets of ``track`` (same humanoid, actuators, torque limits and timestep; no assist). Writes
per motion ``NN_<motion>.npz`` + ``.json`` (``ProjectionResult``: controls, correction, compute),
``NN_<motion>_track.npz`` + ``.json`` (the ``TrackResult`` of the optimised controls, track's
metrics) and ``NN_<motion>_motion.npz`` (the realised motion, a humos-sim motion file that
``metrics``, ``crosscheck``, ``evaluate`` and ``motion convert`` read), and the batch summary
``project.json``; ``--json`` prints it: ``{"items": [{track's item fields,
"hinge_deviation_deg_mean", "root_deviation_mm_mean", "seconds_per_motion_second", "rollouts",
"physics_steps"}]}``.
"""

from __future__ import annotations

from humos_sim.commands._common import MOTION_HELP, add_identity_argument, print_json
from humos_sim.commands.track import _stem
from humos_sim.io import atomic_write_bytes


def add_arguments(parser) -> None:
    parser.add_argument("motions", nargs="+", metavar="MOTION", help=MOTION_HELP)
    add_identity_argument(parser, required=False)
    parser.set_defaults(identity=None)
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--json", action="store_true", help="print the batch summary as JSON")
    parser.add_argument("--backend", choices=("auto", "mujoco", "warp"), default="auto",
                        help="simulation backend (auto: warp when a CUDA device exists, else mujoco); the "
                             "plan is for this backend (float32 MJWarp and float64 MuJoCo plans differ)")
    parser.add_argument("--samples", type=int, default=None, help="rollouts per search round (default 64)")
    parser.add_argument("--iterations", type=int, default=None, help="search rounds per planning step (default 3)")
    parser.add_argument("--horizon", type=float, default=None, metavar="S",
                        help="look-ahead (s) of a planning step, a multiple of --knot (default 0.4)")
    parser.add_argument("--knot", type=float, default=None, metavar="S", help="control knot spacing (s; default 0.1)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the sampling noise (default 0)")
    parser.add_argument("--no-feedforward", action="store_true",
                        help="search around the PD targets alone (default: plus the inverse-dynamics feed-forward)")
    parser.add_argument("--threads", type=int, default=None, help="rollout threads (default: all cores)")


def run(args) -> int:
    import dataclasses  # noqa: PLC0415
    import json  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    from tqdm import tqdm  # noqa: PLC0415

    from humos_sim.body import Identity  # noqa: PLC0415
    from humos_sim.data import load_motion  # noqa: PLC0415
    from humos_sim.errors import InputError  # noqa: PLC0415
    from tracking.controller import TrackConfig  # noqa: PLC0415
    from tracking.projection import ProjectionConfig, Projector  # noqa: PLC0415

    motions = [load_motion(m) for m in args.motions]
    if args.identity is not None:
        identities = [Identity.parse(args.identity)] * len(motions)
    else:
        missing = [spec for spec, m in zip(args.motions, motions) if m.source_identity is None]
        if missing:
            raise InputError(f"option '--identity': motion {missing[0]!r} has no source identity; give "
                             "--identity (a preset, key=value phenotypes or a JSON file)")
        identities = [m.source_identity for m in motions]
    chosen = {"samples": args.samples, "iterations": args.iterations, "horizon_s": args.horizon,
              "knot_s": args.knot, "seed": args.seed}
    config = dataclasses.replace(ProjectionConfig(), **{k: v for k, v in chosen.items() if v is not None})
    track = TrackConfig(feedforward=not args.no_feedforward, nthread=args.threads)
    projector = Projector(config, track, backend=args.backend)
    bars = [tqdm(total=round(m.duration, 2), desc=f"projecting {m.name or spec}", unit="s", position=k,
                 disable=None, bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
            for k, (spec, m) in enumerate(zip(args.motions, motions))]
    try:
        results = projector.project(list(zip(motions, identities)),
                                    progress=lambda i, seconds: bars[i].update(seconds))
    finally:
        for bar in bars:
            bar.close()
    out = Path(args.out)
    summary = {"items": []}
    for k, (spec, result) in enumerate(zip(args.motions, results)):
        result.save(out / _stem(k, result.track.motion or spec))
        summary["items"].append(result.item_dict())
    atomic_write_bytes(out / "project.json", json.dumps(summary, indent=2).encode())
    if args.json:
        print_json(summary)
    else:
        for item in summary["items"]:
            status = "ok  " if item["success"] else "FAIL"
            mpjpe = "n/a" if item["mpjpe_mm"] is None else f"{item['mpjpe_mm']:.1f} mm"
            correction = item["hinge_deviation_deg_mean"] or float("nan")
            print(f"{status} {item['motion']}: MPJPE {mpjpe}, correction {correction:.2f} deg "
                  f"hinges / {item['root_deviation_mm_mean'] or float('nan'):.0f} mm root, "
                  f"{item['seconds_per_motion_second']:.1f} s per s of motion"
                  + (f"; {item['failure_reason']}" if item["failure_reason"] else ""))
        print(f"wrote {len(results)} projections to {out}")
    return 0
