"""Estimated centre of pressure of a mesh on the ground plane (HUMOS §3.4, HUMOS code).

The CoP is the mean of the vertices' ground-plane (x, y) weighted by the HUMOS pressure
weights (:mod:`humos_sim.physics.pressure`); a frame without support (lowest vertex above
SUPPORT_HEIGHT, ~25 cm) has none, and the dynamic-stability term is off there. On float32
CUDA tensors the fused Triton kernels (:mod:`humos_sim.physics.fused`) compute the same.
"""

from __future__ import annotations

import torch

from humos_sim.physics import fused as fused_path
from humos_sim.physics.pressure import pressure_weights, support_mask, weighted_ground_mean


def ground_terms(
    vertices: torch.Tensor, *, fused: bool | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Lowest vertex height, HUMOS CoP and support mask of each frame.

    Args:
        vertices: ``[..., T, V, 3]`` mesh vertices in m (Z up, ground z = 0).
        fused: through the fused Triton kernels (:mod:`humos_sim.physics.fused`) or the
            torch code; None picks the kernels for float32 CUDA vertices when triton is
            installed (also under torch.compile).

    Returns:
        ``(lowest [..., T], cop [..., T, 2], supported [..., T] bool)``; ``cop`` is finite but
        meaningless where unsupported.
    """
    if fused_path.use_fused(vertices, fused):
        return fused_path.lowest_and_cop(vertices)
    heights = vertices[..., 2]
    lowest = heights.amin(-1)
    supported = support_mask(lowest)
    return lowest, weighted_ground_mean(vertices, pressure_weights(heights), supported), supported


def center_of_pressure(
    vertices: torch.Tensor, *, fused: bool | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """HUMOS centre-of-pressure estimate and the support mask: ``(cop [..., T, 2],
    supported [..., T])`` of :func:`ground_terms`."""
    _, cop, supported = ground_terms(vertices, fused=fused)
    return cop, supported
