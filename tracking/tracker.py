"""Batch PD tracking: (motion, identity) pairs through a simulation backend.

``track(items, config)`` loads one body and compiles one humanoid per identity, builds every
item's reference and control sequence (``Prepared``: ``tracking.reference``,
``tracking.controller``), runs them through a ``tracking.backend.Backend`` batch by batch (its
``plan_batches``) and returns one ``TrackResult`` per item (its ``track``). A diverging item is
marked failed with its reason; the others are unaffected. Nothing here depends on which
backend runs: every difference is behind the ``Backend`` interface.

Preparation runs on worker processes once there are enough items (``prepare_many``).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import mujoco
import numpy as np

from humos_sim.body import Body, Identity, load_body
from humos_sim.data import Motion, load_motion
from humos_sim.errors import InputError
from tracking.backend import BACKENDS, Backend, resolve_backend
from tracking.controller import (
    Layout,
    TrackConfig,
    build_model,
    control_sequence,
    control_spec,
    feedforward_torques,
    initial_state,
    reference_touches,
)
from tracking.metrics import failed_result
from tracking.reference import Reference, build_reference, reference_from, without_step_velocity
from tracking.result import TrackResult
from tracking.types import Job, Prepared, Progress

# Fewest items per preparation worker process (our choice): a worker's start (imports ~1.7 s, one
# humanoid per identity ~0.1 s) costs ~50 preparations of a 10 s pair (~40 ms), measured on the
# CI machine (benchmarks/tracking_host.py), so fewer items are prepared serially.
PREPARE_ITEMS_PER_WORKER = 64
NONFINITE_REASON = "non-finite controls or initial state (reference has NaN/inf)"
"""Failure reason of an item whose controls or initial state are not finite (never simulated)."""


# ---- data in: preparing items -----------------------------------------------------------------
def _prepare(motion: Motion, body: Body, model: mujoco.MjModel, layout: Layout, config: TrackConfig) -> Prepared:
    return _assemble(motion.name, body, model, layout, *_reference(motion, body, model, layout, config), config)


def _reference(motion: Motion, body: Body, model: mujoco.MjModel, layout: Layout,
               config: TrackConfig) -> tuple[Reference, np.ndarray | None, np.ndarray | None]:
    """(reference, feed-forward torques or None, the floor contacts it allows or None) of one
    item: the costly part of preparing it."""
    ref = build_reference(motion, body, config.timestep)
    ff = feedforward_torques(model, layout, ref, config) if config.feedforward else None
    return ref, ff, reference_touches(model, layout, ref, config)


def _assemble(name: str, body: Body, model: mujoco.MjModel, layout: Layout, ref: Reference, ff: np.ndarray | None,
              allowed_touch: np.ndarray | None, config: TrackConfig) -> Prepared:
    """The item of a reference, its feed-forward torques (None without) and the floor contacts
    it allows (``reference_touches``): controls, state0."""
    control = control_sequence(layout, ref, config, ff)
    state0 = initial_state(model, ref)
    finite = np.isfinite(control).all() and np.isfinite(state0).all()  # NaN guard before stepping
    job = Job(model, state0, control, control_spec(config)) if finite else None
    return Prepared(name, body.identity, model, layout, ref, job, allowed_touch)


class Tracker:
    """Tracks (motion, identity) pairs with one configuration and backend; keeps one body and
    one compiled humanoid per identity across calls.

    ``backend``: a name (``tracking.backend.BACKEND_CHOICES``) or a ``Backend`` instance."""

    def __init__(self, config: TrackConfig | None = None, backend: str | Backend = "auto"):
        self.config = (config or TrackConfig()).validate()
        self.backend: Backend = (BACKENDS[resolve_backend(backend)](self.config) if isinstance(backend, str)
                                 else backend)
        self._models: dict[str, tuple[Body, mujoco.MjModel, Layout]] = {}

    @property
    def backend_name(self) -> str:
        return self.backend.name

    def model_for(self, identity) -> tuple[Body, mujoco.MjModel, Layout]:
        """(body, MjModel, Layout) of an identity (anything ``Identity.parse`` takes)."""
        identity = Identity.parse(identity)
        if identity.key() not in self._models:
            body = load_body(identity)
            self._models[identity.key()] = (body, *build_model(body, self.config))
        return self._models[identity.key()]

    def prepare(self, motion, identity) -> Prepared:
        """Reference, controls and initial state of one item (``motion``: what
        ``humos_sim.data.load_motion`` takes)."""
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
                for (_, identity), (name, fields, ff, allowed) in zip(items, pool.map(_prepare_in_worker, items,
                                                                                         chunksize=chunk)):
                    out.append(_assemble(name, *self.model_for(identity), reference_from(fields), ff, allowed,
                                         self.config))
        except BrokenProcessPool as error:
            raise RuntimeError(f"preparing {len(items)} items on {workers} worker processes failed: a worker "
                               "died (out of memory, or a __main__ that spawned processes cannot import, such "
                               "as a script read from stdin); prepare with workers=1") from error
        return out

    def run(self, prepared: Sequence[Prepared], progress: Progress | None = None) -> list[TrackResult]:
        """Simulate prepared items; one ``TrackResult`` per item, in order (an item without a
        job fails without simulating)."""
        results: list[TrackResult | None] = [None] * len(prepared)
        runnable = [k for k, p in enumerate(prepared) if p.job is not None]
        for k, p in enumerate(prepared):
            if p.job is None:
                results[k] = failed_result(p, self.config, NONFINITE_REASON, self.backend.name)
                if progress is not None:
                    progress(1)
        for k, result in zip(runnable, self.backend.track([prepared[k] for k in runnable], self.config, progress)):
            results[k] = result
        return results  # type: ignore[return-value]  # every item has its result

    def batches(self, items: Sequence[tuple]) -> list[list[int]]:
        """Item indices grouped into simulation batches (``Backend.plan_batches``: similar
        length, same model sizes, as many as the backend holds at once), in the order ``track``
        runs them."""
        planned = []
        for motion, identity in items:
            _, model, _ = self.model_for(identity)
            planned.append((model, int(round(load_motion(motion).duration / self.config.timestep))))
        return self.backend.plan_batches(planned, control_spec(self.config))

    def track(self, items: Sequence[tuple], progress: Progress | None = None) -> list[TrackResult]:
        """Prepare (``prepare_many``) and simulate every (motion, identity) pair, batch by batch
        (``batches``), so only one batch's references and trajectories are held at a time.
        (Preparing the next batch on a worker thread while one simulates was measured no faster
        on 2 cores: the rollout threads keep the cores busy and the preparation holds the GIL.)"""
        items = [(load_motion(m), i) for m, i in items]
        results: list[TrackResult | None] = [None] * len(items)
        for batch in self.batches(items):
            prepared = self.prepare_many([items[i] for i in batch])
            for i, result in zip(batch, self.run(prepared, progress)):
                results[i] = result
        return results  # type: ignore[return-value]  # every item is in one batch


def preparation_workers(workers: int | None, nitems: int) -> int:
    """Processes ``Tracker.prepare_many`` uses for ``nitems`` items: ``workers`` (at most one per
    item), or by default one per core with at least ``PREPARE_ITEMS_PER_WORKER`` items each."""
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise InputError(f"option 'workers': expected an integer >= 1, got {workers!r}")
        return max(1, min(workers, nitems))
    return max(1, min(os.cpu_count() or 1, nitems // PREPARE_ITEMS_PER_WORKER))


_WORKER_TRACKER: Tracker | None = None
"""A preparation worker process's tracker (``_start_worker``)."""


def _start_worker(config: TrackConfig) -> None:
    global _WORKER_TRACKER  # noqa: PLW0603  (one per worker process, set by the pool's initializer)
    _WORKER_TRACKER = Tracker(config, backend="mujoco")


def _prepare_in_worker(item: tuple) -> tuple[str, dict, np.ndarray | None, np.ndarray | None]:
    """(motion name, reference fields but the step-rate qvel, feed-forward torques or None, the
    floor contacts the reference allows or None) of one item, in a worker process: the costly
    part of ``Tracker.prepare`` (reference interpolation and grounding, inverse dynamics, the
    reference's support). The rest (``reference_from``; controls; initial state) is cheaper to
    redo than to send back."""
    tracker = _WORKER_TRACKER
    if tracker is None:
        raise RuntimeError("_prepare_in_worker runs only in a process started by _start_worker")
    motion = load_motion(item[0])
    ref, ff, allowed = _reference(motion, *tracker.model_for(item[1]), tracker.config)
    return motion.name, without_step_velocity(ref), ff, allowed


def track(items: Sequence[tuple], config: TrackConfig | None = None, *, backend: str | Backend = "auto",
          progress: Progress | None = None) -> list[TrackResult]:
    """Track every (motion, identity) pair; returns one ``TrackResult`` per item, in order.

    ``motion``: anything ``humos_sim.data.load_motion`` takes (a Motion, ``deepmimic:walk``, a
    path); ``identity``: an Identity or anything ``Identity.parse`` takes. Bodies and models are
    built once per identity. ``backend``: a name of ``tracking.backend.BACKENDS`` or a backend
    made beforehand (e.g. ``tracking.warp.WarpBackend(WarpOptions(device="cpu"))``).
    ``progress(n)`` is called as items finish.
    """
    return Tracker(config, backend).track(items, progress)
