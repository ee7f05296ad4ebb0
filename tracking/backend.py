"""The simulation backend interface and the registry of backends by name.

A ``Backend`` runs ``tracking.types.Job`` rollouts (``run``: a ``Trajectory`` per job; the call
a sampling optimiser makes, many copies of one state over short horizons), plans the batches
``Tracker.track`` prepares and simulates at a time (``plan_batches``, by the memory an item
holds on this backend), turns prepared items into ``TrackResult``s (``track``), reports what
it simulated (``cost``) and frees its resources (``close``). ``tracking.tracker.Tracker`` only
talks to this interface.

Backends (``BACKENDS``): ``mujoco`` (CPU, ``mujoco.rollout`` on a thread pool,
``tracking.mujoco_backend``) and ``warp`` (GPU, MuJoCo Warp, ``tracking.warp``); ``auto`` is
``warp`` where a CUDA device exists, else ``mujoco`` (``resolve_backend``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Protocol

import mujoco

from humos_sim.errors import InputError
from tracking.controller import TrackConfig
from tracking.mujoco_backend import MujocoBackend
from tracking.result import TrackResult
from tracking.types import Cost, Job, Prepared, Progress, Trajectory

if TYPE_CHECKING:
    from tracking.warp.backend import WarpBackend

BACKEND_CHOICES = ("auto", "mujoco", "warp")


class Backend(Protocol):
    """What ``Tracker`` needs of a simulation backend (``MujocoBackend``, ``WarpBackend``)."""

    name: str
    """The backend's name in ``BACKENDS``, also recorded in each ``TrackResult.config``."""

    @property
    def cost(self) -> Cost:
        """Rollouts, steps and simulation seconds since the backend was made (cumulative)."""
        ...

    def run(self, jobs: Sequence[Job], progress: Progress | None = None, every: int = 1) -> list[Trajectory]:
        """Open-loop rollouts of ``jobs`` (each from its own initial state): one ``Trajectory``
        per job, in order: the state and sensors of every step, or with ``every`` = k > 1 of
        the steps ``tracking.types.recorded_steps(nstep, k)`` only (what a caller that reads
        every k-th state needs; on the device it is what comes back to the host)."""
        ...

    def plan_batches(self, items: Sequence[tuple[mujoco.MjModel, int]], control_spec: int) -> list[list[int]]:
        """Indices of (model, nstep) items grouped into the batches ``Tracker.track`` prepares
        and simulates at a time (similar length, equal model sizes; as many as this backend
        holds in memory at once), in the order it runs them."""
        ...

    def track(self, prepared: Sequence[Prepared], config: TrackConfig,
              progress: Progress | None = None) -> list[TrackResult]:
        """The ``TrackResult`` of every prepared item, in order; each item needs a job
        (``Tracker.run`` fails those without one before)."""
        ...

    def close(self) -> None:
        """Release threads and memory now (a later call starts them again)."""
        ...


def _warp_backend(config: TrackConfig) -> WarpBackend:
    from tracking.warp.backend import WarpBackend  # noqa: PLC0415  (imports warp, a heavy optional dependency)

    return WarpBackend(max_speed=config.max_speed)


BACKENDS: dict[str, Callable[[TrackConfig], Backend]] = {
    "mujoco": lambda config: MujocoBackend(config.nthread),
    "warp": _warp_backend,
}
"""Backend factories by name: CPU (``mujoco.rollout``) and GPU (MuJoCo Warp, ``tracking.warp``)."""


def resolve_backend(name: str) -> str:
    """The backend ``name`` stands for: ``auto`` is ``warp`` when a CUDA device exists, else ``mujoco``."""
    if name not in BACKEND_CHOICES:
        raise InputError(f"option 'backend': expected one of {BACKEND_CHOICES}, got {name!r}")
    if name != "auto":
        return name
    import torch  # noqa: PLC0415  (a cheap CUDA probe: no warp import on CPU-only machines)

    if not torch.cuda.is_available():
        return "mujoco"
    from tracking.warp.options import cuda_available  # noqa: PLC0415  (imports warp)

    return "warp" if cuda_available() else "mujoco"

