"""CPU tracking throughput vs a bare ``mujoco.rollout`` of the same model and step count.

Runs, on the same machine in one process: (1) the bare rollout — the tracking model (sensors,
assist actuators) rolled out from the same initial states with the same control sequences,
items, steps and threads, so only the tracking machinery differs; (2) the full tracking path of
``tracking.Tracker.track`` (reference + feed-forward + controls, rollout, metrics), bodies and models built beforehand;
(3) its simulate-and-evaluate part alone (``Tracker.run`` on the prepared items, batch by batch). Prints steps/s,
the ratio to the bare rate (goal >= 0.8, docs/design.md "Performance bars") and the realtime factor
(simulated seconds per wall second, all threads together).

    python benchmarks/tracking_cpu.py [--identity adult-male] [--cycles 4] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

CLIPS = ("walk", "run", "jump", "kick", "punch", "spin", "dance_a", "walker/0walk_forward")
# Looping clips are repeated --cycles times so each item simulates a few seconds.
LOOPING = ("walk", "run", "walker/0walk_forward")


def motions(cycles: int) -> list:
    from humos_sim.data import load_motion  # noqa: PLC0415
    from tracking.reference import repeat_cycles  # noqa: PLC0415

    out = []
    for clip in CLIPS:
        motion = load_motion(f"deepmimic:{clip}")
        out.append(repeat_cycles(motion, cycles) if clip in LOOPING else motion)
    return out


def bare_rollout(prepared, batches, nthread: int) -> float:
    """Wall seconds of mujoco.rollout over the same models, initial states, controls and step
    counts, in the tracker's batches (so the physics and the padding are identical)."""
    import mujoco  # noqa: PLC0415
    from mujoco import rollout  # noqa: PLC0415

    from tracking.mujoco_backend import _pad  # noqa: PLC0415

    jobs = [p.job for p in prepared]
    threads = nthread if nthread > 1 else 0
    start = time.perf_counter()
    with rollout.Rollout(nthread=threads) as pool:
        for call in batches:
            members = [jobs[i] for i in call]
            nstep = max(j.nstep for j in members)
            control = np.stack([_pad(j.control, nstep) for j in members])
            datas = [mujoco.MjData(members[0].model) for _ in range(max(threads, 1))]
            pool.rollout([j.model for j in members], datas, np.stack([j.state0 for j in members]), control,
                         control_spec=members[0].control_spec, nstep=nstep)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--identity", default="adult-male")
    parser.add_argument("--cycles", type=int, default=4, help="repetitions of the looping clips")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs; the best is reported")
    parser.add_argument("--threads", type=int, default=None, help="rollout threads (default: all cores)")
    parser.add_argument("--assist", action="store_true")
    parser.add_argument("--feedforward", action="store_true")
    args = parser.parse_args()

    from tracking.controller import TrackConfig  # noqa: PLC0415
    from tracking.tracker import Tracker  # noqa: PLC0415

    config = TrackConfig(assist=args.assist, feedforward=args.feedforward, nthread=args.threads)
    tracker = Tracker(config)
    items = [(m, args.identity) for m in motions(args.cycles)]
    tracker.model_for(args.identity)
    prepared = [tracker.prepare(m, i) for m, i in items]  # warm-up (caches, first calls)
    steps = sum(p.reference.nstep for p in prepared)
    sim_seconds = sum(p.reference.duration for p in prepared)
    nthread = tracker.backend.nthread
    batches = tracker.batches(items)

    bare, full, sim = [], [], []
    for _ in range(args.repeat):
        bare.append(bare_rollout(prepared, batches, nthread))
        start = time.perf_counter()
        tracker.track(items)
        full.append(time.perf_counter() - start)
        start = time.perf_counter()
        for batch in batches:
            tracker.run([prepared[i] for i in batch])
        sim.append(time.perf_counter() - start)
    b, f, s = min(bare), min(full), min(sim)
    print(f"{len(items)} items, {steps} steps ({sim_seconds:.1f} s simulated), {nthread} threads, "
          f"assist={args.assist}, feedforward={args.feedforward}")
    print(f"bare mujoco.rollout      : {steps / b:10.0f} steps/s  (realtime x{sim_seconds / b:.1f})")
    print(f"tracking, full path      : {steps / f:10.0f} steps/s  (realtime x{sim_seconds / f:.1f})  "
          f"ratio {b / f:.2f}")
    print(f"tracking, simulate+eval  : {steps / s:10.0f} steps/s  (realtime x{sim_seconds / s:.1f})  "
          f"ratio {b / s:.2f}")


if __name__ == "__main__":
    main()
