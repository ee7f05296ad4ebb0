"""The records that cross tracking's modules and both backends.

``Job`` (one open-loop rollout: model, initial state, controls) goes into a backend's ``run``,
``Trajectory`` (every step's state and sensors) comes out; ``Prepared`` is one (motion,
identity) item ready to simulate, what ``tracking.tracker.Tracker`` hands a backend's
``track`` (``jobs_of``: their jobs); ``Cost`` is what a backend reports having simulated
(``tracking.backend.Backend``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from humos_sim.errors import InputError

if TYPE_CHECKING:
    from humos_sim.body import Identity
    from tracking.controller import Layout
    from tracking.reference import Reference

Progress = Callable[[int], None]
"""``progress(n)``: called as n more items finish."""


@dataclasses.dataclass(frozen=True, eq=False)
class Job:
    """One open-loop rollout: a model, its initial mjSTATE_FULLPHYSICS state and controls."""

    model: mujoco.MjModel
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
    """What a rollout returns: the state after every recorded step and that step's sensors
    (every step by default; ``Backend.run(jobs, every=k)`` records the steps
    ``recorded_steps(nstep, k)`` only)."""

    state: np.ndarray
    """(nrow, nstate) mjSTATE_FULLPHYSICS after step ``recorded_steps(nstep, every)[r]`` = t
    (time (t + 1) dt); nrow = nstep when ``every`` is 1."""
    sensordata: np.ndarray
    """(nrow, nsensordata) sensors computed during the same step t (at the state of time t dt)."""
    every: int = 1
    """The recording stride the rollout ran with."""


def check_every(every: int) -> int:
    """``every`` if it is a recording stride (an int >= 1), else an ``InputError``."""
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InputError(f"argument 'every': expected a recording stride >= 1, got {every!r}")
    return every


def recorded_steps(nstep: int, every: int = 1) -> np.ndarray:
    """Steps a rollout of ``nstep`` steps records with stride ``every`` (>= 1): every
    ``every``-th step (every - 1, 2 every - 1, ...) and always the last one, (ceil(nstep / every),)."""
    steps = np.arange(every - 1, nstep, every)
    return steps if nstep % every == 0 else np.append(steps, nstep - 1)


@dataclasses.dataclass(frozen=True, eq=False)
class Prepared:
    """One item ready to simulate (or already failed before simulating)."""

    motion_name: str
    identity: Identity
    model: mujoco.MjModel
    layout: Layout
    reference: Reference
    job: Job | None
    """None when the controls were not finite (the item fails without simulating)."""
    allowed_touch: np.ndarray | None = None
    """(nstep + 1, len(layout.touch_bodies)) bool: where a floor contact of that body is not a
    fall (``tracking.controller.reference_touches``); None: nowhere (``contact_rule="feet"``)."""


def jobs_of(prepared: Sequence[Prepared]) -> list[Job]:
    """The jobs of prepared items that all have one (``Backend.track``'s input)."""
    jobs = [p.job for p in prepared]
    if any(job is None for job in jobs):
        raise InputError("prepared: every item needs a job (Tracker.run fails those without one first)")
    return jobs  # type: ignore[return-value]  # no None left


@dataclasses.dataclass(frozen=True)
class Cost:
    """What a backend simulated: rollouts (jobs), physics steps (summed over them) and seconds
    of simulation (CPU: wall seconds of the rollout calls; MuJoCo Warp: device seconds of the
    batches, ``BatchReport.seconds``)."""

    rollouts: int = 0
    steps: int = 0
    seconds: float = 0.0

    def __add__(self, other: Cost) -> Cost:
        return Cost(self.rollouts + other.rollouts, self.steps + other.steps, self.seconds + other.seconds)
