"""CPU backend of PD tracking: ``mujoco.rollout`` on a persistent thread pool.

``run`` groups jobs into rollout calls (``tracking.planning.plan_calls``: equal model sizes,
similar lengths padded by holding the last control) and returns one ``Trajectory`` per job;
``track`` evaluates each trajectory on the host (``tracking.metrics.evaluate``). Implements
``tracking.backend.Backend``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco import rollout

from tracking.controller import TrackConfig
from tracking.metrics import evaluate
from tracking.planning import job_size, model_signature, mujoco_state_size, plan_calls
from tracking.result import TrackResult
from tracking.types import Cost, Job, Prepared, Progress, Trajectory, check_every, jobs_of, recorded_steps

BATCH_THREADS = 2  # items per rollout thread in one batch: enough to balance the threads, few
# enough to bound the memory of prepared references and trajectories (our choice)


class MujocoBackend:
    """CPU backend: ``mujoco.rollout`` with a persistent pool of ``nthread`` threads."""

    name = "mujoco"

    def __init__(self, nthread: int | None = None):
        self.nthread = (os.cpu_count() or 1) if nthread is None else int(nthread)
        self._pool: rollout.Rollout | None = None
        self.cost = Cost()
        """Cumulative rollouts, steps and wall seconds of the rollout calls (``Backend.cost``)."""

    def _rollout(self) -> rollout.Rollout:
        if self._pool is None:
            self._pool = rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        return self._pool

    def close(self) -> None:
        """Stop the thread pool (a later ``run`` starts a new one)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def run(self, jobs: Sequence[Job], progress: Progress | None = None, every: int = 1) -> list[Trajectory]:
        """Roll out every job (``Backend.run``); ``progress(n)`` is called after each call with
        its job count. ``mujoco.rollout`` records every step; ``every`` > 1 keeps the rows of
        ``recorded_steps``."""
        check_every(every)
        out: list[Trajectory | None] = [None] * len(jobs)
        pool = self._rollout()
        for call in plan_calls([job_size(j) for j in jobs]):
            members = [jobs[i] for i in call]
            nstep = max(j.nstep for j in members)
            control = np.stack([_pad(j.control, nstep) for j in members])
            state0 = np.stack([j.state0 for j in members])
            datas = [mujoco.MjData(members[0].model) for _ in range(max(self.nthread, 1))]
            t0 = time.perf_counter()
            state, sensordata = pool.rollout([j.model for j in members], datas, state0, control,
                                             control_spec=members[0].control_spec, nstep=nstep)
            self.cost += Cost(len(members), sum(j.nstep for j in members), time.perf_counter() - t0)
            for i, job, st, sd in zip(call, members, state, sensordata):
                rows = recorded_steps(job.nstep, every) if every > 1 else slice(job.nstep)
                out[i] = Trajectory(state=st[rows], sensordata=sd[rows], every=every)
            if progress is not None:
                progress(len(call))
        return out  # type: ignore[return-value]  # every index was filled by its call

    def plan_batches(self, items: Sequence[tuple[mujoco.MjModel, int]], control_spec: int) -> list[list[int]]:
        """``Backend.plan_batches``: at most ``BATCH_THREADS`` items per thread, each holding
        its rollout's state and sensor output per step."""
        sizes = [(model_signature(model, control_spec), nstep, 8 * (mujoco_state_size(model) + model.nsensordata))
                 for model, nstep in items]
        return plan_calls(sizes, max_items=BATCH_THREADS * max(self.nthread, 1))

    def track(self, prepared: Sequence[Prepared], config: TrackConfig,
              progress: Progress | None = None) -> list[TrackResult]:
        """``Backend.track``: every item rolled out (``run``) and evaluated on the host."""
        trajectories = self.run(jobs_of(prepared), progress)
        return [evaluate(p, t, config, self.name) for p, t in zip(prepared, trajectories)]


def _pad(control: np.ndarray, nstep: int) -> np.ndarray:
    """Controls extended to ``nstep`` rows by holding the last one."""
    if control.shape[0] == nstep:
        return control
    return np.concatenate([control, np.repeat(control[-1:], nstep - control.shape[0], axis=0)])
