"""MuJoCo Warp backend of PD tracking: thousands of (motion, identity) pairs stepped at once.

Same inputs as the CPU backend (``tracking.types.Job``: a compiled humanoid, its initial
mjSTATE_FULLPHYSICS state, the per-step controls in ``tracking.controller.control_spec``
layout) and the same outputs, for ``nworld`` worlds per batch on one warp device (a CUDA GPU,
or warp's "cpu" device for tests); every world carries its own identity in one batched MJWarp
model (``tracking.warp.model``). Implements ``tracking.backend.Backend``.

Batches larger than the device memory allows are split (``tracking.warp.memory.plan_worlds``),
and a batch whose contact or constraint buffers overflow (``Data.overflow``) is rerun with
doubled buffers. Batches are pipelined through the engine's two host slots
(``tracking.warp.engine``): batch k is enqueued (uploads, loop, output copies) before batch
k - 1's outputs are read, so the host fills inputs (``tracking.warp.inputs``) and splits
outputs while the device runs.

Two result forms:
- ``WarpBackend.run(jobs)`` returns ``Trajectory`` objects (every step's state and sensors, or
  every k-th step's with ``every=k``), a drop-in for the CPU backend's ``run``
  (``tracking.metrics.evaluate`` applies unchanged); its memory grows with nstep / k x nworld,
  so it is meant for tests, small batches and short horizons (a sampling search's rollouts).
- ``WarpBackend.track`` / ``run_reduced`` / ``iter_reduced`` reduce on the device to what
  ``tracking.metrics.evaluate`` reads (``tracking.warp.reduction``: ``FramePlan``, ``Reduced``),
  which ``evaluate_reduced_batch`` turns into the same ``TrackResult`` as ``evaluate``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Generator, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np

from tracking.controller import TrackConfig
from tracking.planning import model_signature, plan_calls
from tracking.result import TrackResult
from tracking.types import Cost, Job, Prepared, Progress, Trajectory, check_every, jobs_of
from tracking.warp.engine import Engine, Launched
from tracking.warp.inputs import batch_inputs
from tracking.warp.memory import data_bytes_per_world, io_bytes_per_world, physical_memory, plan_worlds
from tracking.warp.model import identity_fields, tree_key
from tracking.warp.options import WarpOptions
from tracking.warp.reduction import FramePlan, Reduced, evaluate_reduced_batch, frame_plan

_MAX_BUFFER_DOUBLINGS = 3  # an overflowing batch reruns with 2x, 4x, 8x the buffers, then fails (our choice)
# Jobs per Reduced that iter_reduced yields (ours): small enough that evaluating the first piece
# overlaps copying out the rest of a batch, large enough to vectorise the evaluation.
_YIELD_WORLDS = 1024
# Share of the machine's memory one batch's prepared items may hold (their step-rate reference
# qpos/qvel and controls, ~8.5 MB per 10 s pair): 32 GiB, ~3 800 such pairs, on the 128 GiB GPU
# machines (our choice; the device splits a batch further by its own memory, plan_worlds).
PREPARED_MEMORY_FRACTION = 0.25
# Engines kept between calls (ours): three, so that a search alternating three batch shapes (the
# samples of a planning round, its rescue rounds on a few clips, the one-knot commits;
# tracking.projection) builds each once.
ENGINE_CACHE = 3
# Largest ratio of an engine's worlds to a batch's jobs for which the engine is reused (ours): a
# padded world costs a full world's step, so a batch of under 1/8 of the worlds gets its own engine.
ENGINE_REUSE_WASTE = 8


@dataclasses.dataclass
class BatchReport:
    """What one batch did (for benchmarks and logs). Batches overlap: the host fills a batch's
    inputs and reads the previous batch's outputs while the device runs it, so the device and
    host seconds of a call add up to more than its wall time."""

    nworld: int
    njobs: int
    nstep: int
    seconds: float
    """Device seconds of its uploads, simulation and reference kinematics (CUDA events; warp's
    CPU device: the host seconds of running them). The engine's first batch includes its
    compilation run."""
    bytes_per_world: int
    buffer_doublings: int
    build_seconds: float = 0.0
    """Building the engine (batched model, data, device and host buffers) and compiling and
    capturing its loop, on its first batch; 0 when a previous batch's or call's engine was reused."""
    input_seconds: float = 0.0
    """Host seconds filling the batch's host input buffers (``batch_inputs``)."""
    launch_seconds: float = 0.0
    """Host seconds enqueuing it (on warp's CPU device: running it)."""
    launch_phases: dict[str, float] = dataclasses.field(default_factory=dict)
    """``launch_seconds`` by phase (uploads, reset, loop, downloads): where enqueuing blocked,
    if it did."""
    copy_seconds: float = 0.0
    """Device seconds copying its outputs to the host."""
    wait_seconds: float = 0.0
    """Host seconds blocked waiting for it to finish on the device."""
    output_seconds: float = 0.0
    """Host seconds reading its results and splitting them per job (the caller's work on the
    yielded batch is included when it runs inline)."""


class WarpBackend:
    """Tracking backend on MuJoCo Warp (``tracking.backend.Backend``)."""

    name = "warp"

    def __init__(self, options: WarpOptions | None = None, max_speed: float = 1.0e3):
        self.options = (options or WarpOptions()).validate()
        self.max_speed = float(max_speed)
        self.device = self.options.resolved_device()
        self.reports: list[BatchReport] = []
        self.cost = Cost()
        """Cumulative rollouts, steps and device seconds of the delivered batches (``Backend.cost``)."""
        self._engines: list[tuple[tuple, Engine]] = []  # most recently used last

    def _cached_engine(self, key: tuple, nstep: int, njobs: int) -> Engine | None:
        """A recent engine built for ``key`` (same tree, batched fields, shapes, mode and stride)
        that holds ``njobs`` jobs of ``nstep`` steps per batch: at least ``nstep`` steps, and
        at least ``njobs`` worlds or as many as the memory allowed when it was planned, but not
        more than ``ENGINE_REUSE_WASTE`` times the worlds needed. A batch that fills an engine
        only in part pads it (``batch_inputs``), which costs less than building and capturing
        a new one (a search alternating batch sizes, ``tracking.projection``). Else None, and
        the least recently used engines are released until at most ``ENGINE_CACHE - 1`` stay,
        so that their device memory is free before the next one is planned."""
        for k, (cached_key, engine) in enumerate(self._engines):
            worlds_ok = engine.nworld >= njobs or engine.nworld < engine.planned_jobs  # memory-bound
            if (cached_key == key and engine.nstep >= nstep and worlds_ok
                    and engine.nworld <= ENGINE_REUSE_WASTE * njobs):
                self._engines.append(self._engines.pop(k))
                return engine
        del self._engines[:max(0, len(self._engines) - (ENGINE_CACHE - 1))]
        return None

    def _remember(self, key: tuple, engine: Engine) -> None:
        """Keep ``engine`` as the most recently used (``_cached_engine``)."""
        self._engines = [(k, e) for k, e in self._engines if e is not engine] + [(key, engine)]

    def close(self) -> None:
        """Free the cached engines' device and pinned host memory now."""
        self._engines = []

    def run(self, jobs: Sequence[Job], progress: Progress | None = None, every: int = 1) -> list[Trajectory]:
        """Every job's ``Trajectory`` (``Backend.run``: the state after every step, or every
        ``every``-th, and that step's sensors), like ``MujocoBackend.run``. Device and host
        memory grow with nstep / every: for small batches or short horizons."""
        check_every(every)
        out: list[Trajectory | None] = [None] * len(jobs)
        for idx, outputs in self._batches(jobs, None, "full", progress, every):
            states, sensors = outputs["states"], outputs["sensors"]
            for w, i in enumerate(idx):
                job = jobs[i]
                nrow = -(-job.nstep // every)
                state = np.zeros((nrow, job.state0.size))
                state[:, :states.shape[2]] = states[w, :nrow]
                out[i] = Trajectory(state=state, sensordata=sensors[w, :nrow].astype(np.float64), every=every)
        return out  # type: ignore[return-value]  # every job was in one batch

    def run_reduced(self, jobs: Sequence[Job], plans: Sequence[FramePlan],
                    progress: Progress | None = None) -> list[Reduced]:
        """Every job's device-reduced outcome (a ``Reduced`` of one job each)."""
        out: list[Reduced | None] = [None] * len(jobs)
        for idx, reduced in self.iter_reduced(jobs, plans, progress):
            for k, i in enumerate(idx):
                out[i] = reduced.item(k)
        return out  # type: ignore[return-value]  # every job was in one batch

    def iter_reduced(self, jobs: Sequence[Job], plans: Sequence[FramePlan],
                     progress: Progress | None = None) -> Iterator[tuple[list[int], Reduced]]:
        """Yield (job indices, their ``Reduced``) per batch and per ``FramePlan.shape_key``
        within it, in pieces of at most ``_YIELD_WORLDS`` jobs (a caller evaluating on a thread
        starts on the first while the next are copied out). The device runs the next batch
        meanwhile (``_batches``). The arrays are copies: the engine's buffers are reused."""
        for idx, outputs in self._batches(jobs, plans, "reduced", progress):
            window_mean, frame_qpos, scalars = outputs["window_mean"], outputs["frame_qpos"], outputs["scalars"]
            errors = [outputs[name] for name in ("joint_error", "relative_error", "hinge_error")]
            diverged, touch = outputs["diverged"], outputs["touch"]
            groups: dict[tuple, list[int]] = {}
            for world, i in enumerate(idx):
                groups.setdefault(plans[i].shape_key, []).append(world)
            pieces = [(key, worlds[start:start + _YIELD_WORLDS]) for key, worlds in groups.items()
                      for start in range(0, len(worlds), _YIELD_WORLDS)]
            for (nstep, nwindow), worlds in pieces:
                w = np.asarray(worlds)
                group_plans = [plans[idx[k]] for k in worlds]
                frames = np.stack([p.frame_index for p in group_plans])
                rows = w[:, None]
                yield [idx[k] for k in worlds], Reduced(
                    frame_qpos=frame_qpos[rows, frames].astype(np.float64),
                    joint_error=errors[0][rows, frames].astype(np.float64),
                    relative_error=errors[1][rows, frames].astype(np.float64),
                    hinge_error=errors[2][rows, frames].astype(np.float64),
                    window_means=window_mean[w, :nwindow],
                    step_scalars=scalars[w, :nstep],
                    diverged_step=diverged[w, 0], diverged_code=diverged[w, 1],
                    first_touch_step=touch[w, 0], first_touch_mask=touch[w, 1],
                    max_speed=self.max_speed)

    # ---- batching ----
    def _batches(self, jobs: Sequence[Job], plans: Sequence[FramePlan] | None, mode: str,
                 progress: Progress | None, every: int = 1) -> Iterator[tuple[list[int], dict[str, np.ndarray]]]:
        """Yield (job indices, ``Engine.outputs``) batch by batch, pipelined: batch k is
        launched before batch k - 1 is yielded, so the device runs it while the caller reads
        k - 1's outputs and the next inputs are filled. The outputs are valid until the
        generator is resumed."""
        groups: dict[tuple, list[int]] = {}
        tree_keys: dict[int, tuple] = {}
        for i, job in enumerate(jobs):
            if id(job.model) not in tree_keys:
                tree_keys[id(job.model)] = tree_key(job.model)
            key = (tree_keys[id(job.model)], job.control_spec, job.control.shape[1])
            groups.setdefault(key, []).append(i)
        for members in groups.values():
            members = sorted(members, key=lambda i: -jobs[i].nstep)
            models = list({id(jobs[i].model): jobs[i].model for i in members}.values())
            fields = identity_fields(models) if len(models) > 1 else []
            template = jobs[members[0]].model
            nstep_max = jobs[members[0]].nstep
            ncontrol = jobs[members[0]].control.shape[1]
            qfrc = getattr(jobs[members[0]], "qfrc_applied", None) is not None
            nframe = max(len(plans[i].unique_steps) for i in members) if plans else 1
            nslot = max(len(plans[i].edges) for i in members) if plans else 1
            nwindow = max(len(plans[i].frame_steps) for i in members) if plans else 1
            layout = plans[members[0]].layout if plans else None
            engine_key = (tree_keys[id(template)], jobs[members[0]].control_spec, tuple(fields),
                          nframe, nslot, nwindow, ncontrol, qfrc, mode, every)
            engine = self._cached_engine(engine_key, nstep_max, len(members))
            options = self.options if engine is None else engine.options
            for doubling in range(_MAX_BUFFER_DOUBLINGS + 1):
                build = 0.0
                if engine is None:
                    t0 = time.perf_counter()
                    io_bytes, host_bytes = io_bytes_per_world(nstep_max, nframe, nslot, nwindow, ncontrol,
                                                              template.nq, template.nv, template.nsensordata, qfrc,
                                                              mode, every)
                    per_world = data_bytes_per_world(template, options, self.device) + io_bytes
                    nworld = plan_worlds(per_world, len(members), options, self.device, host_bytes)
                    engine = Engine(template, fields, nworld, nstep_max, nframe, nslot, nwindow, ncontrol,
                                    int(qfrc), mode, self.device, options, layout, self.max_speed, every)
                    engine.bytes_per_world = per_world
                    engine.planned_jobs = len(members)
                    build = time.perf_counter() - t0
                done, flight = [], None
                try:
                    for start in range(0, len(members), engine.nworld):
                        idx = members[start:start + engine.nworld]
                        t0 = time.perf_counter()
                        nstep = batch_inputs(jobs, plans, idx, engine)
                        input_seconds = time.perf_counter() - t0
                        launched = engine.launch(nstep)
                        report = BatchReport(engine.nworld, len(idx), nstep, 0.0, engine.bytes_per_world,
                                             doubling, build + launched.warmup_seconds, input_seconds,
                                             launched.host_seconds, launch_phases=launched.phases)
                        build = 0.0
                        previous, flight = flight, (idx, launched, report)
                        if previous is not None:
                            if not (yield from self._deliver(engine, jobs, *previous, progress)):
                                break
                            done.extend(previous[0])
                    else:
                        previous, flight = flight, None
                        if previous is not None and (yield from self._deliver(engine, jobs, *previous, progress)):
                            done.extend(previous[0])
                finally:
                    if flight is not None:  # an overflow, or the caller stopped: let it finish first
                        engine.wait(flight[1])
                if len(done) == len(members):
                    self._remember(engine_key, engine)
                    break
                engine = None  # releases the overflowed engine before the larger one is planned
                members = [i for i in members if i not in set(done)]
                options = dataclasses.replace(options, nconmax=2 * options.nconmax, njmax=2 * options.njmax)
            else:
                raise RuntimeError(f"MuJoCo Warp contact/constraint buffers overflowed even at nconmax="
                                   f"{options.nconmax // 2}, njmax={options.njmax // 2} per world")

    def _deliver(self, engine: Engine, jobs: Sequence[Job], idx: list[int], launched: Launched, report: BatchReport,
                 progress: Progress | None) -> Generator[tuple[list[int], dict[str, np.ndarray]], None, bool]:
        """Wait for a launched batch; yield its outputs unless its buffers overflowed. Returns
        whether it was yielded."""
        t0 = time.perf_counter()
        overflow, report.seconds, report.copy_seconds = engine.wait(launched)
        report.wait_seconds = time.perf_counter() - t0
        if overflow:
            return False
        self.reports.append(report)
        self.cost += Cost(len(idx), sum(jobs[i].nstep for i in idx), report.seconds)
        t0 = time.perf_counter()
        yield idx, engine.outputs(launched)
        report.output_seconds = time.perf_counter() - t0
        if progress is not None:
            progress(len(idx))
        return True

    # ---- the Backend interface beyond run ----
    def plan_batches(self, items: Sequence[tuple[mujoco.MjModel, int]], control_spec: int) -> list[list[int]]:
        """``Backend.plan_batches``: one batch as large as ``PREPARED_MEMORY_FRACTION`` of the
        host memory holds prepared (the step-rate reference and controls; the device reduces,
        so no per-step outputs), which the device splits further by its own memory."""
        sizes = [(model_signature(model, control_spec), nstep,
                  8 * (model.nq + model.nv + mujoco.mj_stateSize(model, control_spec))) for model, nstep in items]
        return plan_calls(sizes, max_bytes=int(PREPARED_MEMORY_FRACTION * physical_memory()))

    def track(self, prepared: Sequence[Prepared], config: TrackConfig,
              progress: Progress | None = None) -> list[TrackResult]:
        """``Backend.track`` through the device-reduced path: each batch is evaluated
        (``evaluate_reduced_batch``) on a worker thread while the device simulates the next."""
        results: list[TrackResult | None] = [None] * len(prepared)
        config_dict = config.to_dict()

        def evaluate_batch(idx: list[int], reduced: Reduced) -> None:
            for k, result in zip(idx, evaluate_reduced_batch([prepared[k] for k in idx], reduced, config, self.name,
                                                             config_dict=config_dict)):
                results[k] = result

        jobs = jobs_of(prepared)
        plans = [frame_plan(p) for p in prepared]
        with ThreadPoolExecutor(max_workers=1) as worker:
            pending = []
            for idx, reduced in self.iter_reduced(jobs, plans, progress):
                pending.append(worker.submit(evaluate_batch, idx, reduced))
            for future in pending:
                future.result()
        return results  # type: ignore[return-value]  # every item was in one batch

