"""How the MuJoCo Warp backend runs (``WarpOptions``) and whether it can (``select_backend``).

``WarpOptions`` goes into ``tracking.warp.backend.WarpBackend``: the warp device, batch size
limits, contact and constraint buffers per world, CUDA graph capture.
"""

from __future__ import annotations

import dataclasses

import warp as wp

from humos_sim.errors import InputError
from tracking.backend import resolve_backend


def select_backend(name: str) -> str:
    """The tracking backend ``name`` stands for: "auto" is "warp" when warp sees a CUDA device,
    else "mujoco"; "mujoco" and "warp" are themselves."""
    if name != "auto":
        return resolve_backend(name)  # validates the name
    _init_warp()
    return "warp" if wp.get_cuda_device_count() > 0 else "mujoco"


def _init_warp() -> None:
    """Initialise warp quietly (no banner, no module-load lines on stdout)."""
    if wp.config.log_level < wp.LOG_WARNING:
        wp.config.log_level = wp.LOG_WARNING
    wp.init()


@dataclasses.dataclass(frozen=True)
class WarpOptions:
    """How the MuJoCo Warp backend lays out and runs its batches."""

    device: str | None = None
    """Warp device ("cuda:0", "cpu"); None: the first CUDA device if there is one, else "cpu"."""
    max_worlds: int | None = None
    """Most worlds in one batch; None: as many as device memory allows (CPU device: 4096)."""
    memory_fraction: float = 0.85
    """Share of the device's free memory one batch may take (the rest is headroom for warp's
    allocator and the CUDA graph), and of the host's available memory its host buffers may."""
    nconmax: int = 64
    """Contacts allocated per world (a pool of nconmax x nworld shared by all worlds). Standing
    on both feet makes 16 floor contacts (4 per foot box); a body lying flat ~50."""
    njmax: int = 256
    """Constraint rows per world: 4 per pyramidal contact, 1 per active joint limit (a fallen
    body: ~200). An overflow reruns the batch with both doubled."""
    graph_steps: int = 50
    """Physics steps per captured CUDA graph (replayed nstep / graph_steps times)."""
    cuda_graph: bool = True
    """Capture the step loop in a CUDA graph on CUDA devices (False: launch step by step)."""

    def validate(self) -> "WarpOptions":
        if self.max_worlds is not None and (not isinstance(self.max_worlds, int) or self.max_worlds < 1):
            raise InputError(f"option 'max_worlds': expected None or an integer >= 1, got {self.max_worlds!r}")
        if not 0 < self.memory_fraction <= 1:
            raise InputError(f"option 'memory_fraction': expected a number in (0, 1], got {self.memory_fraction!r}")
        for name in ("nconmax", "njmax", "graph_steps"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise InputError(f"option {name!r}: expected an integer >= 1, got {value!r}")
        return self

    def resolved_device(self) -> str:
        _init_warp()
        if self.device is not None:
            return str(wp.get_device(self.device))
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
