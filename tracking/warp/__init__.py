"""MuJoCo Warp backend of PD tracking (GPU; warp's "cpu" device for tests), one module per stage.

- ``options``: ``WarpOptions`` (device, batch limits, buffers, CUDA graphs), ``cuda_available``;
- ``model``: one batched MJWarp model for many identities of one kinematic tree;
- ``memory``: the engine's arrays, bytes per world, worlds per batch (``plan_worlds``);
- ``kernels``: the warp kernels around ``mujoco_warp.step`` (controls, on-device reductions);
- ``engine``: ``Engine``, the device loop of one batch shape (upload, step, reduce, download);
- ``inputs``: a batch's jobs filled into an engine's host buffers;
- ``reduction``: ``FramePlan`` (what to keep), ``Reduced`` (what came back) and their
  ``TrackResult``s (``evaluate_reduced_batch``);
- ``backend``: ``WarpBackend`` (``tracking.backend.Backend``); ``tracking.track`` takes one.

Everything here imports warp and mujoco_warp; the rest of ``tracking`` imports this package
only through the backend registry (``tracking.backend.BACKENDS``).
"""

from tracking.warp.backend import BatchReport, WarpBackend
from tracking.warp.options import WarpOptions, cuda_available

__all__ = ["BatchReport", "WarpBackend", "WarpOptions", "cuda_available"]
