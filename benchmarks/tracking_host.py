"""Host side of the GPU tracking path, per world, on any machine (no GPU needed).

The full path of ``tracking.warp.WarpBackend.track`` is the device loop plus host work
per world: filling the batch's inputs (``tracking.warp.inputs.batch_inputs``: controls, sum and frame slots,
reference frames) and turning the device-reduced outcome into ``TrackResult``s
(``evaluate_reduced_batch``). This times both for ``--worlds`` repeated pairs of ``--duration``
s: the inputs into a real engine's host buffers (warp's CPU device), the evaluation on the
outcome of a 2-world run on the CPU device tiled to ``--worlds`` (so nothing is simulated at
that size). Each part is run ``--repeats`` times; the fastest (warm allocator, least
disturbed) is printed.

    python benchmarks/tracking_host.py                       # 1024 worlds, 2 s pairs
    python benchmarks/tracking_host.py --duration 10 --worlds 512
    python benchmarks/tracking_host.py --duration 10 --worlds 64 --prepare-pairs 256   # + parallel preparation

Needs the bodies of ``--identities`` in $HUMOS_SIM_CACHE_DIR (or anny to build them).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np
from tracking_gpu import prepare, repeat


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=1024, help="worlds (pairs) in the batch")
    parser.add_argument("--duration", type=float, default=2.0, help="seconds per pair")
    parser.add_argument("--unique", type=int, default=16, help="distinct pairs prepared, repeated to --worlds")
    parser.add_argument("--identities", default="adult-male,adult-female", help="comma-separated identities")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--assist", action="store_true", help="assisted tracking (adds the residual percentiles)")
    parser.add_argument("--prepare-pairs", type=int, default=0,
                        help="also time preparing this many distinct pairs on --workers processes")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="preparation processes")
    args = parser.parse_args()

    from tracking.controller import TrackConfig  # noqa: PLC0415
    from tracking.tracker import Tracker  # noqa: PLC0415
    from tracking.warp import WarpBackend, WarpOptions  # noqa: PLC0415
    from tracking.warp import reduction as rd  # noqa: PLC0415
    from tracking.warp.engine import Engine  # noqa: PLC0415
    from tracking.warp.inputs import batch_inputs  # noqa: PLC0415
    from tracking.warp.model import identity_fields  # noqa: PLC0415

    config = TrackConfig(assist=args.assist)
    tracker = Tracker(config, backend="mujoco")
    identities = [s for s in args.identities.split(",") if s]
    prepared, prep = prepare(tracker, args.duration, args.unique, identities)
    items = repeat(prepared, args.worlds)
    jobs = [p.job for p in items]
    start = time.perf_counter()
    plans = [rd.frame_plan(p) for p in items]
    plan_s = (time.perf_counter() - start) / args.worlds
    models = list({id(j.model): j.model for j in jobs}.values())
    nframe = max(len(p.unique_steps) for p in plans)
    nslot, nwindow = max(len(p.edges) for p in plans), max(len(p.frame_steps) for p in plans)
    engine = Engine(jobs[0].model, identity_fields(models), args.worlds, jobs[0].nstep, nframe, nslot,
                    nwindow, jobs[0].control.shape[1], 0, "reduced", "cpu", WarpOptions(device="cpu"),
                    plans[0].layout, config.max_speed)
    inputs_s = np.inf
    for _ in range(args.repeats):
        start = time.perf_counter()
        batch_inputs(jobs, plans, list(range(args.worlds)), engine)
        inputs_s = min(inputs_s, (time.perf_counter() - start) / args.worlds)

    backend = WarpBackend(WarpOptions(device="cpu"), max_speed=config.max_speed)
    (_, small), = backend.iter_reduced(jobs[:2], plans[:2])
    tiles = -(-args.worlds // 2)
    reduced = rd.Reduced(**{f.name: getattr(small, f.name) if f.name == "max_speed"
                            else np.concatenate([getattr(small, f.name)] * tiles)[:args.worlds]
                            for f in dataclasses.fields(small)})
    config_dict = config.to_dict()
    evaluate_s = np.inf
    for _ in range(args.repeats):
        start = time.perf_counter()
        results = rd.evaluate_reduced_batch(items, reduced, config, config_dict=config_dict)
        evaluate_s = min(evaluate_s, (time.perf_counter() - start) / args.worlds)
        del results
    print(f"{args.worlds} worlds, {args.duration:g} s pairs ({jobs[0].nstep} steps): host preparation "
          f"{prep * 1e3:.1f} ms, frame plan {plan_s * 1e3:.3f} ms, inputs {inputs_s * 1e3:.3f} ms, "
          f"evaluation {evaluate_s * 1e3:.3f} ms per world", flush=True)
    if args.prepare_pairs:
        _, serial = prepare(tracker, args.duration, args.prepare_pairs, identities)
        _, parallel = prepare(tracker, args.duration, args.prepare_pairs, identities, workers=args.workers)
        print(f"preparing {args.prepare_pairs} distinct {args.duration:g} s pairs: {serial * 1e3:.1f} ms per pair "
              f"on one process, {parallel * 1e3:.1f} ms on {args.workers} (start included): "
              f"{serial / parallel:.2f}x", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
