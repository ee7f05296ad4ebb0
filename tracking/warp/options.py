"""How the MuJoCo Warp backend runs (``WarpOptions``) and whether it can (``cuda_available``).

``WarpOptions`` goes into ``tracking.warp.backend.WarpBackend``: the warp device, batch size
limits, contact and constraint buffers per world, CUDA graph capture.
"""

from __future__ import annotations

import dataclasses

import warp as wp

from humos_sim import options


def cuda_available() -> bool:
    """Whether warp sees a CUDA device (``tracking.backend.resolve_backend``'s "auto")."""
    _init_warp()
    return wp.get_cuda_device_count() > 0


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

    def validate(self, prefix: str = "") -> WarpOptions:
        options.check_types(self, prefix)
        for name in ("max_worlds", "nconmax", "njmax", "graph_steps"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise options.bad_value(options.path(prefix, name), "an integer >= 1", getattr(self, name))
        options.in_range(self, "memory_fraction", 0.0, 1.0, low_open=True, prefix=prefix)
        return self

    def resolved_device(self) -> str:
        _init_warp()
        if self.device is not None:
            return str(wp.get_device(self.device))
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
