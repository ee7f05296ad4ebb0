"""GPU tracking throughput (MuJoCo Warp) vs a bare ``mujoco_warp.step`` and the CPU rollout.

In one run, on one warp device:

1. memory: device bytes one world takes (MJWarp Data + batched model rows, measured) plus its
   inputs/outputs for a ``--duration`` s clip, and the worlds one batch can hold;
2. rates at each ``--worlds`` count: steps/s (world-steps per second) of the bare
   ``mujoco_warp.step`` of the same batched model (same identities, CUDA graph of
   ``--graph-steps`` steps), once with the first controls held and once with each step's
   tracked controls (the humanoids then move, and contact, as in tracking: the denominator of
   the ratios), of the tracking device loop alone, and of the full tracking path (host batch
   arrays, upload, simulate with controls and reductions, download, ``evaluate_reduced_batch``),
   cold (a first call: it builds the engine) and warm (a second call on the same backend, which
   reuses it, as every batch after the first does), and pipelined (``--pipeline-batches``
   batches of that many worlds in one warm call: each batch's evaluation overlaps the next
   batch on the device, as in any run of more pairs than one batch holds); ratio full / bare
   (goal >= 0.7), and where the seconds went;
3. identity groups: the bare step of one batched model of N worlds vs ``--groups`` separate
   models (one identity each) of N / groups worlds stepped one after another;
4. CPU: ``mujoco.rollout`` of the same jobs on all cores (``--cpu-threads``) and on one, and
   the warm GPU tracking rate over each (goal >= 100x);
5. pairs: wall time to track ``--pairs`` pairs of ``--duration`` s (and fractions of it, to show
   how the time grows with the count), split into device batches by free memory.

Pairs are (motion window, identity): windows of DeepMimic's looping walk/run clips, each
starting at another frame, so pairs differ; ``--unique`` distinct pairs are prepared on the host
(reference, controls, initial state: ``tracking.tracker.Tracker.prepare_many``, on one process per
core in the pairs section) and repeated to the requested counts. Host preparation is reported per
pair, apart from the device path: on one core and on all of them.

    python benchmarks/tracking_gpu.py                      # 1024/4096/8192 worlds, 10 000 pairs of 10 s
    python benchmarks/tracking_gpu.py --quick              # < 2 min: small sizes, 256 pairs of 2 s
    python benchmarks/tracking_gpu.py --worlds 4096 --steps 1000 --pairs 2000 --duration 10 --assist

Needs the bodies of ``--identities`` in $HUMOS_SIM_CACHE_DIR (or anny to build them).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import platform
import sys
import time

import numpy as np

CLIPS = ("walk", "run")  # looping DeepMimic clips, repeated to any duration


def _line(label: str, text: str) -> None:
    print(f"{label:<34s} {text}", flush=True)


def motion_windows(duration: float, count: int) -> list:
    """``count`` distinct windows of ``duration`` s cut from the looping clips, repeated."""
    from humos_sim.data import load_motion  # noqa: PLC0415
    from tracking.reference import repeat_cycles  # noqa: PLC0415

    out = []
    for k in range(count):
        name = CLIPS[k % len(CLIPS)]
        motion = load_motion(f"deepmimic:{name}")
        frames = int(round(duration * motion.fps)) + 1
        start = (k // len(CLIPS)) * 3  # every window starts 3 frames later
        cycles = int(np.ceil((start + frames) / (motion.num_frames - 1))) + 1
        long = repeat_cycles(motion, cycles)
        out.append(long.replace(root_translation=long.root_translation[start:start + frames],
                                rotations=long.rotations[start:start + frames], name=f"{name}@{start}"))
    return out


def prepare(tracker, duration: float, unique: int, identities: list[str], workers: int = 1) -> tuple[list, float]:
    """``unique`` prepared pairs of ``duration`` s and the mean host wall seconds per pair, on
    ``workers`` processes (``Tracker.prepare_many``; their start included)."""
    windows = motion_windows(duration, max(1, -(-unique // len(identities))))
    items = [(w, identity) for w in windows for identity in identities][:unique]
    for identity in identities:
        tracker.model_for(identity)
    start = time.perf_counter()
    prepared = tracker.prepare_many(items, workers)
    return prepared, (time.perf_counter() - start) / len(prepared)


def repeat(prepared: list, count: int) -> list:
    return [prepared[k % len(prepared)] for k in range(count)]


def bare_step_rate(jobs: list, nstep: int, graph_steps: int, device: str, controls: bool = False) -> float:
    """World-steps/s of ``mujoco_warp.step`` alone on the batched model of ``jobs``: with the
    first step's controls held (``controls`` False), or with each step's controls of the jobs
    (uploaded once; ``tracking.warp.kernels.pre_step`` without reductions copies a step's row to
    ``ctrl``, ``advance`` counts steps), so that the humanoids move as in the tracking loop."""
    import mujoco_warp as mjw  # noqa: PLC0415
    import warp as wp  # noqa: PLC0415

    from tracking.warp import WarpOptions, kernels  # noqa: PLC0415
    from tracking.warp.engine import fill_rows, ncontrol_layout  # noqa: PLC0415
    from tracking.warp.model import identity_fields  # noqa: PLC0415

    models = list({id(j.model): j.model for j in jobs}.values())
    index = {id(m): k for k, m in enumerate(models)}
    fields = identity_fields(models) if len(models) > 1 else []
    nworld = len(jobs)
    opts = WarpOptions()
    with wp.ScopedDevice(device):
        m = mjw.put_model(models[0], batch_sizes={f: nworld for f in fields})
        m.opt.warn_overflow = 0
        for name in fields:
            target = getattr(m, name)
            table = np.stack([np.asarray(getattr(mm, name), dtype=np.float64) for mm in models])
            rows = table[[index[id(j.model)] for j in jobs]]
            target.assign(rows.reshape(target.shape + tuple(getattr(target.dtype, "_shape_", ()))).astype(np.float32))
        d = mjw.make_data(models[0], nworld=nworld, nconmax=opts.nconmax, njmax=opts.njmax)
        nq, nv = models[0].nq, models[0].nv
        qpos0 = np.stack([j.state0[1:1 + nq] for j in jobs]).astype(np.float32)
        qvel0 = np.stack([j.state0[1 + nq:1 + nq + nv] for j in jobs]).astype(np.float32)
        d.qpos.assign(qpos0)
        d.qvel.assign(qvel0)
        nu = models[0].nu
        d.ctrl.assign(np.stack([j.control[0, :nu] for j in jobs]).astype(np.float32))
        replays = max(1, nstep // graph_steps)
        step_fn = functools.partial(mjw.step, m, d)  # held controls
        if controls:
            nu, has_mocap = ncontrol_layout(models[0], jobs[0].control.shape[1])
            rows = replays * graph_steps
            table = np.empty((nworld, rows, jobs[0].control.shape[1]), dtype=np.float32)
            for w, j in enumerate(jobs):
                fill_rows(table[w], j.control)
            control, counter = wp.array(table, dtype=float), wp.zeros(1, dtype=int)
            nsteps, unused = wp.full(nworld, rows, dtype=int), wp.zeros((1, 1, 1), dtype=float)
            empty2, acc = wp.zeros((1, 1), dtype=int), wp.zeros((1, 1), dtype=wp.float64)
            empty3 = wp.zeros((1, 1, 1), dtype=wp.float64)

            def moving_step() -> None:
                wp.launch(kernels.pre_step, dim=nworld,
                          inputs=[m.actuator_gainprm, m.actuator_biasprm, m.actuator_forcerange, d.qpos, d.qvel,
                                  counter, nsteps, control, unused, nu, has_mocap, 0, 0, 0, empty2, empty2],
                          outputs=[d.ctrl, d.qfrc_applied, d.mocap_pos, d.mocap_quat, acc, empty3, unused, unused])
                mjw.step(m, d)
                wp.launch(kernels.advance, dim=1, inputs=[], outputs=[counter])

            step_fn = moving_step
        step_fn()  # compile, load
        wp.synchronize_device()
        graph = None
        if wp.get_device(device).is_cuda:
            with wp.ScopedCapture(device=device, force_module_load=False) as capture:
                for _ in range(graph_steps):
                    step_fn()
            graph = capture.graph
        d.qpos.assign(qpos0)  # time from the initial state (the warm-up and capture stepped it)
        d.qvel.assign(qvel0)
        if controls:
            counter.zero_()
        start = time.perf_counter()
        for _ in range(replays):
            if graph is not None:
                wp.capture_launch(graph)
            else:
                for _ in range(graph_steps):
                    step_fn()
        wp.synchronize_device()
        seconds = time.perf_counter() - start
    return nworld * replays * graph_steps / seconds


def tracking_rate(prepared: list, config, options, device: str, batches: int) -> dict:
    """Steps/s of tracking ``prepared`` (one batch): the device loop, and the full path of a
    first (cold) call and of a second call on the same backend (warm: its engine and host buffers
    reused); then the pipelined rate, a warm call of ``batches`` batches of as many worlds, where
    each batch is evaluated while the device runs the next (only the last one's is not hidden)."""
    from tracking.warp import WarpBackend  # noqa: PLC0415

    def timed(backend, items) -> float:
        start = time.perf_counter()
        backend.track(items, config)
        return time.perf_counter() - start

    backend = WarpBackend(options, max_speed=config.max_speed)
    steps = sum(p.reference.nstep for p in prepared)
    walls = [timed(backend, prepared) for _ in range(2)]
    cold = [r for r in backend.reports if r.build_seconds > 0]
    warm = backend.reports[len(cold):]
    backend.close()
    rates = {"loop": steps / sum(r.seconds for r in warm), "cold": steps / walls[0], "warm": steps / walls[1],
             "cold_parts": breakdown(cold, walls[0]), "warm_parts": breakdown(warm, walls[1])}
    if batches > 1:
        backend = WarpBackend(dataclasses.replace(options, max_worlds=len(prepared)), max_speed=config.max_speed)
        items = prepared * batches
        timed(backend, items)  # builds the engine of this job count
        del backend.reports[:]
        wall = timed(backend, items)
        backend.close()
        rates.update(pipelined=batches * steps / wall, pipelined_parts=breakdown(backend.reports, wall))
    return rates


def breakdown(reports: list, wall: float) -> str:
    """Where the wall time of one ``WarpBackend.track`` call went (s), from its batch reports: the
    device's seconds (which overlap the host's), then the main thread's parts, which add up to
    the wall time with the rest (mostly waiting for the worker's last evaluations)."""
    device = sum(r.seconds + r.copy_seconds for r in reports)
    parts = {"build": sum(r.build_seconds for r in reports), "inputs": sum(r.input_seconds for r in reports),
             "launch": sum(r.launch_seconds for r in reports),
             "waiting on device": sum(r.wait_seconds for r in reports),
             "outputs": sum(r.output_seconds for r in reports)}
    parts["rest"] = wall - sum(parts.values())
    phases = {}
    for r in reports:
        for k, v in r.launch_phases.items():
            phases[k] = phases.get(k, 0.0) + v
    return (f"device {device:.2f} | host: " + ", ".join(f"{k} {v:.2f}" for k, v in parts.items())
            + " | launch: " + ", ".join(f"{k} {v:.2f}" for k, v in phases.items()))


def cpu_rate(prepared: list, threads: int, nstep: int) -> float:
    """World-steps/s of ``mujoco.rollout`` (bare, same jobs truncated to ``nstep``) on ``threads``."""
    import mujoco  # noqa: PLC0415
    from mujoco import rollout  # noqa: PLC0415

    jobs = [p.job for p in prepared]
    nstep = min([nstep] + [j.nstep for j in jobs])
    state0 = np.stack([j.state0 for j in jobs])
    control = np.stack([j.control[:nstep] for j in jobs])
    datas = [mujoco.MjData(jobs[0].model) for _ in range(threads)]
    with rollout.Rollout(nthread=threads if threads > 1 else 0) as pool:
        pool.rollout([j.model for j in jobs], datas, state0, control[:, :10], control_spec=jobs[0].control_spec,
                     nstep=10)  # warm-up
        start = time.perf_counter()
        pool.rollout([j.model for j in jobs], datas, state0, control, control_spec=jobs[0].control_spec, nstep=nstep)
        seconds = time.perf_counter() - start
    return len(jobs) * nstep / seconds


def _section(name: str, run) -> None:
    """Run one benchmark section; a failure is printed as its line and the others still run."""
    try:
        run()
    except Exception as exc:  # noqa: BLE001  (a benchmark reports every section it can)
        _line(name, f"FAILED: {type(exc).__name__}: {exc}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", default="1024,4096,8192", help="comma-separated world counts for the rates")
    parser.add_argument("--steps", type=int, default=2500, help="physics steps per world in the rate runs (5 s)")
    parser.add_argument("--pairs", type=int, default=10000, help="pairs tracked in the wall-time run")
    parser.add_argument("--fractions", default="0.125,0.25,0.5,1",
                        help="fractions of --pairs also timed (growth with the count)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per pair in the wall-time run")
    parser.add_argument("--unique", type=int, default=64, help="distinct pairs prepared on the host")
    parser.add_argument("--identities", default="adult-male,adult-female", help="comma-separated identities")
    parser.add_argument("--groups", type=int, default=8, help="identity groups compared at the middle world count")
    parser.add_argument("--cpu-threads", type=int, default=None, help="mujoco.rollout threads (default: all cores)")
    parser.add_argument("--cpu-steps", type=int, default=500, help="steps per rollout in the CPU rate")
    parser.add_argument("--graph-steps", type=int, default=50, help="steps per captured CUDA graph")
    parser.add_argument("--pipeline-batches", type=int, default=3,
                        help="batches in the pipelined rate at each world count (1: not measured)")
    parser.add_argument("--assist", action="store_true", help="assisted tracking (root assist actuators)")
    parser.add_argument("--device", default=None, help="warp device (default: cuda:0 if present, else cpu)")
    parser.add_argument("--quick", action="store_true", help="small sizes: finishes in < 2 min on a GPU")
    parser.add_argument("--skip", default="", help="comma-separated sections to skip: rates,groups,cpu,pairs")
    args = parser.parse_args()
    if args.quick:
        args.worlds, args.steps, args.pairs, args.duration = "256,1024", 200, 256, 2.0
        args.fractions, args.unique, args.cpu_steps, args.groups = "0.5,1", 16, 200, 4
    skip = set(filter(None, args.skip.split(",")))

    import mujoco  # noqa: PLC0415
    import mujoco_warp  # noqa: PLC0415
    import warp as wp  # noqa: PLC0415

    from tracking.controller import TrackConfig  # noqa: PLC0415
    from tracking.tracker import Tracker  # noqa: PLC0415
    from tracking.warp import WarpBackend, WarpOptions  # noqa: PLC0415
    from tracking.warp.memory import data_bytes_per_world, io_bytes_per_world, plan_worlds  # noqa: PLC0415

    config = TrackConfig(assist=args.assist)
    options = WarpOptions(device=args.device, graph_steps=args.graph_steps)
    device = options.resolved_device()
    dev = wp.get_device(device)
    identities = [s for s in args.identities.split(",") if s]
    worlds = [int(w) for w in args.worlds.split(",") if w]
    threads = args.cpu_threads or os.cpu_count() or 1
    _line("device", f"{dev.name} ({device}), {dev.total_memory / 2**30:.1f} GiB total, "
                    f"{(dev.free_memory if dev.is_cuda else 0) / 2**30:.1f} GiB free")
    _line("versions", f"mujoco {mujoco.__version__}, mujoco_warp {mujoco_warp.__version__}, warp {wp.__version__}, "
                      f"python {platform.python_version()}, {os.cpu_count()} CPU cores")
    _line("config", f"assist={config.assist}, dt={config.timestep} s, identities={identities}, "
                    f"graph_steps={args.graph_steps}, nconmax={options.nconmax}, njmax={options.njmax}")
    tracker = Tracker(config, backend="mujoco")

    # ---- rates -----------------------------------------------------------------------------------
    dt = config.timestep
    rate_prepared, prep_rate = prepare(tracker, args.steps * dt, min(args.unique, max(worlds)), identities)
    _line("host preparation", f"{prep_rate * 1e3:.0f} ms per {args.steps * dt:g} s pair (reference, controls)")
    model = rate_prepared[0].model
    per_data = data_bytes_per_world(model, options, device)
    ncontrol = rate_prepared[0].job.control.shape[1]
    nstep_pair = int(round(args.duration / dt))
    frames_pair = int(round(args.duration * rate_prepared[0].reference.fps)) + 1
    # window slots: the frame steps and the run's ends (tracking.warp.reduction.FramePlan.edges)
    io_pair, host_pair = io_bytes_per_world(nstep_pair, frames_pair, frames_pair + 2, frames_pair, ncontrol, model.nq,
                                            model.nv, model.nsensordata, False, "reduced")
    cap = plan_worlds(per_data + io_pair, 10**9, options, device, host_pair)
    _line("memory per world", f"{per_data / 2**20:.2f} MiB MJWarp data+model, +{io_pair / 2**20:.2f} MiB "
                              f"inputs/outputs of a {args.duration:g} s pair, {host_pair / 2**20:.2f} MiB of "
                              f"host buffers -> {cap} worlds per batch")
    mid = worlds[len(worlds) // 2]
    state = {"cpu": None, "cpu1": None}

    def cpu_section() -> None:
        cpu_items = repeat(rate_prepared, max(2 * threads, 8))
        nstep = min(args.cpu_steps, args.steps)
        state["cpu"] = cpu_rate(cpu_items, threads, nstep)
        state["cpu1"] = cpu_rate(cpu_items[:8], 1, nstep)
        _line("CPU mujoco.rollout (bare)", f"{state['cpu']:12.0f} steps/s on {threads} threads, "
                                           f"{state['cpu1']:.0f} on one")

    def rates_section() -> None:
        WarpBackend(options).track(repeat(rate_prepared, 2), config)  # compile outside timing
        for nworld in worlds:
            items = repeat(rate_prepared, nworld)
            bare = bare_step_rate([p.job for p in items], args.steps, args.graph_steps, device)
            moving = bare_step_rate([p.job for p in items], args.steps, args.graph_steps, device, controls=True)
            r = tracking_rate(items, config, options, device, args.pipeline_batches)
            _line(f"rates @ {nworld} worlds", f"bare step, held controls {bare:11.0f} steps/s | with the tracked "
                                              f"controls {moving:11.0f} steps/s (the denominator below)")
            text = (f"tracking loop {r['loop']:11.0f} ({r['loop'] / moving:.2f}x) | full path "
                    f"cold {r['cold']:11.0f} ({r['cold'] / moving:.2f}x), warm {r['warm']:11.0f} steps/s "
                    f"({r['warm'] / moving:.2f}x bare")
            if state["cpu"]:
                text += f", {r['warm'] / state['cpu']:.1f}x CPU, {r['warm'] / state['cpu1']:.0f}x one core"
            text += ")"
            _line("", text)
            _line("", f"seconds cold: {r['cold_parts']} | warm: {r['warm_parts']}")
            if "pipelined" in r:
                _line("", f"pipelined, {args.pipeline_batches} batches of {nworld} worlds: {r['pipelined']:11.0f} "
                          f"steps/s ({r['pipelined'] / moving:.2f}x bare) | seconds: {r['pipelined_parts']}")

    def groups_section() -> None:
        items = repeat(rate_prepared, mid)
        one = bare_step_rate([p.job for p in items], args.steps, args.graph_steps, device)
        per = max(1, mid // args.groups)
        seconds = 0.0  # groups run one after another: their times add up
        for g in range(args.groups):
            group = [rate_prepared[g % len(rate_prepared)].job] * per
            seconds += per * args.steps / bare_step_rate(group, args.steps, args.graph_steps, device)
        grouped = args.groups * per * args.steps / seconds
        _line(f"identities @ {mid} worlds", f"one batched model {one:11.0f} steps/s | {args.groups} groups of {per} "
                                            f"worlds {grouped:11.0f} steps/s ({one / grouped:.2f}x for batching)")

    def pairs_section() -> None:
        _, prep_one = prepare(tracker, args.duration, min(args.unique, 8), identities)
        pair_prepared, prep_pair = prepare(tracker, args.duration, args.unique, identities, workers=threads)
        _line("host preparation", f"{prep_one * 1e3:.0f} ms per {args.duration:g} s pair on one core, "
                                  f"{prep_pair * 1e3:.1f} ms on {min(threads, args.unique)} processes "
                                  f"({args.unique} pairs, start included): {args.pairs} distinct pairs "
                                  f"add {args.pairs * prep_pair:.0f} s")
        fractions = sorted({float(f) for f in args.fractions.split(",") if f})
        previous = None
        for fraction in fractions:
            count = max(1, int(round(fraction * args.pairs)))
            items = repeat(pair_prepared, count)
            backend = WarpBackend(options, max_speed=config.max_speed)
            start = time.perf_counter()
            results = backend.track(items, config)
            wall = time.perf_counter() - start
            loop = sum(r.seconds for r in backend.reports)
            ok = sum(r.success for r in results)
            growth = f", x{wall / previous[1]:.2f} for x{count / previous[0]:.2f} pairs" if previous else ""
            _line(f"track {count} pairs of {args.duration:g} s",
                  f"{wall:8.1f} s wall ({loop:.1f} s device loop, {len(backend.reports)} batches of "
                  f"<= {backend.reports[0].nworld} worlds), {count / wall:.1f} pairs/s, "
                  f"{count * nstep_pair / wall:.0f} steps/s, {ok}/{count} succeeded{growth}")
            _line("", f"seconds: {breakdown(backend.reports, wall)}")
            backend.close()
            previous = (count, wall)

    sections = {"cpu": cpu_section, "rates": rates_section, "groups": groups_section, "pairs": pairs_section}
    for name, run in sections.items():
        if name not in skip and not (name == "groups" and args.groups < 2):
            _section(name, run)
    return 0


if __name__ == "__main__":
    sys.exit(main())
