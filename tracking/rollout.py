"""Batch PD tracking: (motion, identity) pairs through a simulation backend.

``track(items, config)`` loads one body and compiles one humanoid per identity, builds every
item's reference and control sequence, runs them all through the backend and turns each
trajectory into a ``TrackResult`` (``tracking.metrics``). A diverging item is marked failed with
its reason; the others are unaffected.

Backends (``BACKENDS``): ``mujoco`` (CPU, ``mujoco.rollout`` on a persistent thread pool) and
``warp`` (GPU, MuJoCo Warp, ``tracking.warp_backend``); ``auto`` is ``warp`` where a CUDA device
exists, else ``mujoco``.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from humos_sim.errors import InputError
from tracking.controller import (
    TrackConfig,
    build_model,
    control_sequence,
    control_spec,
    feedforward_torques,
    initial_state,
)
from tracking.reference import build_reference, reference_from, without_step_velocity

BACKEND_CHOICES = ("auto", "mujoco", "warp")
MAX_PAD_RATIO = 1.25  # rollouts of one call share nstep: pad at most 25 % (our choice)
MAX_CALL_BYTES = 256 * 2**20  # state + sensor output of one rollout call (bounds memory; our choice)
BATCH_THREADS = 2  # items per rollout thread in one batch: enough to balance the threads, few
# enough to bound the memory of prepared references and trajectories (our choice)
# Share of the machine's memory one GPU batch's prepared items may hold (their step-rate reference
# qpos/qvel and controls, ~8.5 MB per 10 s pair): 32 GiB, ~3 800 such pairs, on the 128 GiB GPU
# machines (our choice; the device splits a batch further by its own memory, warp_backend.plan_worlds).
PREPARED_MEMORY_FRACTION = 0.25
# Fewest items per preparation worker process (our choice): a worker's start (imports ~1.7 s, one
# humanoid per identity ~0.1 s) costs ~50 preparations of a 10 s pair (~40 ms), measured on the
# CI machine (benchmarks/tracking_host.py), so fewer items are prepared serially.
PREPARE_ITEMS_PER_WORKER = 64


# ---- model: backends ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Job:
    """One open-loop rollout: a model, its initial mjSTATE_FULLPHYSICS state and controls."""

    model: object
    state0: np.ndarray
    """(nstate,) initial state."""
    control: np.ndarray
    """(nstep, ncontrol) controls in ``control_spec`` layout."""
    control_spec: int

    @property
    def nstep(self) -> int:
        return int(self.control.shape[0])


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """What a rollout returns: the state after every step and the sensors of every step."""

    state: np.ndarray
    """(nstep, nstate) mjSTATE_FULLPHYSICS after step t (time (t + 1) dt)."""
    sensordata: np.ndarray
    """(nstep, nsensordata) sensors computed during step t (at the state of time t dt)."""


def model_signature(model, spec: int) -> tuple:
    """What rollouts of one call must share: model sizes and the control layout."""
    return (model.nq, model.nv, model.nu, model.nmocap, model.nsensordata, int(spec))


def job_size(job: Job) -> tuple[tuple, int, int]:
    """(signature, nstep, output bytes per step) of a job, for ``plan_calls``."""
    row = job.state0.size + job.model.nsensordata
    return model_signature(job.model, job.control_spec), job.nstep, 8 * row


def plan_calls(sizes: Sequence[tuple[tuple, int, int]], max_items: int | None = None,
               max_pad_ratio: float = MAX_PAD_RATIO, max_bytes: int = MAX_CALL_BYTES) -> list[list[int]]:
    """Group items, given as (signature, nstep, bytes per step), into rollout calls: equal
    signatures, lengths within ``max_pad_ratio`` of each other (shorter ones are padded), at most
    ``max_items`` items and ``max_bytes`` of output per call. Returns lists of item indices."""
    calls: list[list[int]] = []
    order = sorted(range(len(sizes)), key=lambda i: (sizes[i][0], sizes[i][1]))
    for i in order:
        signature, nstep, row = sizes[i]
        if calls:
            last = calls[-1]
            first_signature, first_nstep, _ = sizes[last[0]]
            fits = (first_signature == signature and nstep <= max_pad_ratio * first_nstep
                    and row * nstep * (len(last) + 1) <= max_bytes
                    and (max_items is None or len(last) < max_items))
            if fits:
                last.append(i)
                continue
        calls.append([i])
    return calls


class MujocoBackend:
    """CPU backend: ``mujoco.rollout`` with a persistent pool of ``nthread`` threads."""

    name = "mujoco"

    def __init__(self, nthread: int | None = None):
        self.nthread = (os.cpu_count() or 1) if nthread is None else int(nthread)
        self._pool = None

    def _rollout(self):
        from mujoco import rollout  # noqa: PLC0415

        if self._pool is None:
            self._pool = rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        return self._pool

    def close(self) -> None:
        """Stop the thread pool (a later ``run`` starts a new one)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def run(self, jobs: Sequence[Job], progress: Callable[[int], None] | None = None) -> list[Trajectory]:
        """Roll out every job; ``progress(n)`` is called after each call with its job count."""
        import mujoco  # noqa: PLC0415

        out: list[Trajectory | None] = [None] * len(jobs)
        pool = self._rollout()
        for call in plan_calls([job_size(j) for j in jobs]):
            members = [jobs[i] for i in call]
            nstep = max(j.nstep for j in members)
            control = np.stack([_pad(j.control, nstep) for j in members])
            state0 = np.stack([j.state0 for j in members])
            datas = [mujoco.MjData(members[0].model) for _ in range(max(self.nthread, 1))]
            state, sensordata = pool.rollout([j.model for j in members], datas, state0, control,
                                             control_spec=members[0].control_spec, nstep=nstep)
            for i, job, st, sd in zip(call, members, state, sensordata):
                out[i] = Trajectory(state=st[:job.nstep], sensordata=sd[:job.nstep])
            if progress is not None:
                progress(len(call))
        return out


def _pad(control: np.ndarray, nstep: int) -> np.ndarray:
    """Controls extended to ``nstep`` rows by holding the last one."""
    if control.shape[0] == nstep:
        return control
    return np.concatenate([control, np.repeat(control[-1:], nstep - control.shape[0], axis=0)])


def _warp_backend(config: TrackConfig):
    from tracking.warp_backend import WarpBackend  # noqa: PLC0415  (imports warp)

    return WarpBackend(max_speed=config.max_speed)


BACKENDS: dict[str, Callable[[TrackConfig], object]] = {
    "mujoco": lambda config: MujocoBackend(config.nthread),
    "warp": _warp_backend,
}
"""Backend factories by name: CPU (``mujoco.rollout``) and GPU (MuJoCo Warp, ``tracking.warp_backend``)."""


def resolve_backend(name: str) -> str:
    """The backend ``name`` stands for: ``auto`` is ``warp`` when a CUDA device exists, else ``mujoco``."""
    if name not in BACKEND_CHOICES:
        raise InputError(f"option 'backend': expected one of {BACKEND_CHOICES}, got {name!r}")
    if name != "auto":
        return name
    import torch  # noqa: PLC0415  (a cheap CUDA probe: no warp import on CPU-only machines)

    if not torch.cuda.is_available():
        return "mujoco"
    from tracking.warp_backend import select_backend  # noqa: PLC0415

    return select_backend(name)


# ---- data in: preparing items -----------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Prepared:
    """One item ready to simulate (or already failed before simulating)."""

    motion_name: str
    identity: object
    model: object
    layout: object
    reference: object
    job: Job | None
    """None when the controls were not finite (the item fails without simulating)."""


def _prepare(motion, body, model, layout, config: TrackConfig) -> Prepared:
    return _assemble(motion.name, body, model, layout, *_reference(motion, body, model, layout, config), config)


def _reference(motion, body, model, layout, config: TrackConfig) -> tuple:
    """(reference, feed-forward torques or None) of one item: the costly part of preparing it."""
    ref = build_reference(motion, body, config.timestep)
    return ref, feedforward_torques(model, layout, ref, config) if config.feedforward else None


def _assemble(name: str, body, model, layout, ref, ff: np.ndarray | None, config: TrackConfig) -> Prepared:
    """The item of a reference and its feed-forward torques (None without): controls, state0."""
    control = control_sequence(layout, ref, config, ff)
    state0 = initial_state(model, ref)
    finite = np.isfinite(control).all() and np.isfinite(state0).all()  # NaN guard before stepping
    job = Job(model, state0, control, control_spec(config)) if finite else None
    return Prepared(name, body.identity, model, layout, ref, job)


class Tracker:
    """Tracks (motion, identity) pairs with one configuration and backend; keeps one body and
    one compiled humanoid per identity across calls."""

    def __init__(self, config: TrackConfig | None = None, backend: str = "auto"):
        self.config = (config or TrackConfig()).validate()
        self.backend_name = resolve_backend(backend)
        self.backend = BACKENDS[self.backend_name](self.config)
        self._models: dict[str, tuple] = {}

    def model_for(self, identity) -> tuple:
        """(body, MjModel, Layout) of an identity (anything ``Identity.parse`` takes)."""
        from humos_sim.body import Identity, load_body  # noqa: PLC0415

        identity = Identity.parse(identity)
        if identity.key() not in self._models:
            body = load_body(identity)
            self._models[identity.key()] = (body, *build_model(body, self.config))
        return self._models[identity.key()]

    def prepare(self, motion, identity) -> Prepared:
        """Reference, controls and initial state of one item (``motion``: what
        ``humos_sim.data.load_motion`` takes)."""
        from humos_sim.data import load_motion  # noqa: PLC0415

        body, model, layout = self.model_for(identity)
        return _prepare(load_motion(motion), body, model, layout, self.config)

    def prepare_many(self, items: Sequence[tuple], workers: int | None = None) -> list[Prepared]:
        """``prepare`` of every (motion, identity) pair, in order, on ``workers`` processes
        (``preparation_workers``: by default one per core once there are enough items). Each
        worker builds its own humanoids; the items come back attached to this tracker's, so they
        equal serial preparation's."""
        workers = preparation_workers(workers, len(items))
        if workers == 1:
            return [self.prepare(motion, identity) for motion, identity in items]
        context = multiprocessing.get_context("spawn")  # no fork of a process holding threads or CUDA
        chunk = max(1, len(items) // (4 * workers))  # a few chunks per worker balance uneven lengths
        out = []
        try:
            with ProcessPoolExecutor(workers, mp_context=context, initializer=_start_worker,
                                     initargs=(self.config,)) as pool:
                for (_, identity), (name, fields, ff) in zip(items, pool.map(_prepare_in_worker, items,
                                                                                chunksize=chunk)):
                    out.append(_assemble(name, *self.model_for(identity), reference_from(fields), ff,
                                         self.config))
        except BrokenProcessPool as error:
            raise RuntimeError(f"preparing {len(items)} items on {workers} worker processes failed: a worker "
                               "died (out of memory, or a __main__ that spawned processes cannot import, such "
                               "as a script read from stdin); prepare with workers=1") from error
        return out

    def run(self, prepared: Sequence[Prepared], progress: Callable[[int], None] | None = None) -> list:
        """Simulate prepared items; one ``TrackResult`` per item, in order."""
        from tracking.metrics import evaluate, failed_result  # noqa: PLC0415

        if self.backend_name == "warp":  # device-reduced results, no per-step states on the host
            from tracking.warp_backend import track_prepared  # noqa: PLC0415

            return track_prepared(prepared, self.config, self.backend, progress)
        runnable = [p for p in prepared if p.job is not None]
        trajectories = self.backend.run([p.job for p in runnable], progress)
        by_item = {id(p): t for p, t in zip(runnable, trajectories)}
        results = []
        for p in prepared:
            if p.job is None:
                results.append(failed_result(p, self.config, "non-finite controls or initial state "
                                             "(reference has NaN/inf)", self.backend_name))
                if progress is not None:
                    progress(1)
            else:
                results.append(evaluate(p, by_item[id(p)], self.config, self.backend_name))
        return results

    def batches(self, items: Sequence[tuple]) -> list[list[int]]:
        """Item indices grouped into simulation batches (similar length, same model sizes; on the
        CPU at most ``BATCH_THREADS`` items per thread, on the GPU as many as
        ``PREPARED_MEMORY_FRACTION`` of the host memory holds prepared), in the order ``track``
        runs them."""
        from humos_sim.data import load_motion  # noqa: PLC0415

        spec = control_spec(self.config)
        sizes = []
        for motion, identity in items:
            _, model, _ = self.model_for(identity)
            nstep = int(round(load_motion(motion).duration / self.config.timestep))
            sizes.append((model_signature(model, spec), nstep, self._bytes_per_step(model, spec)))
        if self.backend_name == "warp":  # one batch as large as the host memory for prepared items allows
            return plan_calls(sizes, max_bytes=int(PREPARED_MEMORY_FRACTION * physical_memory()))
        return plan_calls(sizes, max_items=BATCH_THREADS * max(self.backend.nthread, 1))

    def _bytes_per_step(self, model, spec: int) -> int:
        """Host bytes one item holds per physics step while its batch runs: the rollout's state and
        sensor output (CPU), or the prepared step-rate reference and controls (GPU, which reduces
        on the device)."""
        import mujoco  # noqa: PLC0415

        if self.backend_name == "warp":
            return 8 * (model.nq + model.nv + mujoco.mj_stateSize(model, spec))
        return 8 * (mujoco_state_size(model) + model.nsensordata)

    def track(self, items: Sequence[tuple], progress: Callable[[int], None] | None = None) -> list:
        """Prepare (``prepare_many``) and simulate every (motion, identity) pair, batch by batch
        (``batches``), so only one batch's references and trajectories are held at a time.
        (Preparing the next batch on a worker thread while one simulates was measured no faster
        on 2 cores: the rollout threads keep the cores busy and the preparation holds the GIL.)"""
        from humos_sim.data import load_motion  # noqa: PLC0415

        items = [(load_motion(m), i) for m, i in items]
        results: list = [None] * len(items)
        for batch in self.batches(items):
            prepared = self.prepare_many([items[i] for i in batch])
            for i, result in zip(batch, self.run(prepared, progress)):
                results[i] = result
        return results


def preparation_workers(workers: int | None, nitems: int) -> int:
    """Processes ``Tracker.prepare_many`` uses for ``nitems`` items: ``workers`` (at most one per
    item), or by default one per core with at least ``PREPARE_ITEMS_PER_WORKER`` items each."""
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise InputError(f"option 'workers': expected an integer >= 1, got {workers!r}")
        return max(1, min(workers, nitems))
    return max(1, min(os.cpu_count() or 1, nitems // PREPARE_ITEMS_PER_WORKER))


_WORKER_TRACKER: "Tracker | None" = None
"""A preparation worker process's tracker (``_start_worker``)."""


def _start_worker(config: TrackConfig) -> None:
    global _WORKER_TRACKER  # noqa: PLW0603  (one per worker process, set by the pool's initializer)
    _WORKER_TRACKER = Tracker(config, backend="mujoco")


def _prepare_in_worker(item: tuple) -> tuple:
    """(motion name, reference fields but the step-rate qvel, feed-forward torques or None) of
    one item, in a worker process: the costly part of ``Tracker.prepare`` (reference
    interpolation and grounding, inverse dynamics). The rest (``reference_from``; controls;
    initial state) is cheaper to redo than to send back."""
    from humos_sim.data import load_motion  # noqa: PLC0415

    motion = load_motion(item[0])
    ref, ff = _reference(motion, *_WORKER_TRACKER.model_for(item[1]), _WORKER_TRACKER.config)
    return motion.name, without_step_velocity(ref), ff


def physical_memory() -> int:
    """Bytes of memory of this machine."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def mujoco_state_size(model) -> int:
    """Length of an mjSTATE_FULLPHYSICS vector of ``model``."""
    import mujoco  # noqa: PLC0415

    return mujoco.mj_stateSize(model, int(mujoco.mjtState.mjSTATE_FULLPHYSICS))


def track(items: Sequence[tuple], config: TrackConfig | None = None, *, backend: str = "auto",
          progress: Callable[[int], None] | None = None) -> list:
    """Track every (motion, identity) pair; returns one ``TrackResult`` per item, in order.

    ``motion``: anything ``humos_sim.data.load_motion`` takes (a Motion, ``deepmimic:walk``, a
    path); ``identity``: an Identity or anything ``Identity.parse`` takes. Bodies and models are
    built once per identity. ``progress(n)`` is called as items finish.
    """
    return Tracker(config, backend).track(items, progress)
