"""The HUMOS pressure model of a mesh on the ground plane (HUMOS §3.4, HUMOS code).

Each vertex at height h above the ground z = 0 gets a pressure weight

    w(h) = exp(-COP_W h)   for h >= 0   (vertices near the ground press most)
    w(h) = 1 - COP_K h     for h < 0    (penetrating vertices press more, linearly)

A frame has no support when max w < COP_SUPPORT_MIN, i.e. the lowest vertex is above
SUPPORT_HEIGHT (~25 cm, HUMOS §3.4). The torch estimate (:mod:`humos_sim.physics.cop`) and
the fused Triton kernels (:mod:`humos_sim.physics.fused`) both build on these definitions.
"""

from __future__ import annotations

import math

import torch

COP_W = 30.0  # 1/m, HUMOS code (docs/design.md): decay of the weight above the ground
COP_K = 100.0  # 1/m, HUMOS code (docs/design.md; IPMAN's cop_k): growth of the weight below ground
COP_SUPPORT_MIN = 5e-4  # HUMOS code (docs/design.md): no support when the largest weight is below this
SUPPORT_HEIGHT = math.log(1.0 / COP_SUPPORT_MIN) / COP_W  # = 0.2534 m, HUMOS §3.4 "> 25 cm"


def pressure_weights(heights: torch.Tensor) -> torch.Tensor:
    """HUMOS per-vertex pressure weights for heights above the ground (any shape, m).

    Written as exp(-COP_W h+) + COP_K h- with h+ = max(h, 0), h- = max(-h, 0): equal to
    the two-branch definition, continuous at h = 0, and free of the overflow (and NaN
    gradients) that exp(-COP_W h) would give far below the ground.
    """
    above = heights.clamp(min=0.0)
    below = (-heights).clamp(min=0.0)
    return torch.exp(-COP_W * above) + COP_K * below


def support_mask(lowest: torch.Tensor) -> torch.Tensor:
    """Ground support from the lowest vertex height per frame: max w >= COP_SUPPORT_MIN.

    The weight decreases with height, so the largest weight is the lowest vertex's.
    """
    return pressure_weights(lowest) >= COP_SUPPORT_MIN


def weighted_ground_mean(
    vertices: torch.Tensor, weights: torch.Tensor, supported: torch.Tensor
) -> torch.Tensor:
    """Weighted mean ground-plane position ``[..., T, 2]`` of ``vertices [..., T, V, 3]``.

    Unsupported frames divide by 1 instead of their (vanishing) total weight.
    """
    moment = torch.einsum("...vk,...v->...k", vertices, weights)[..., :2]
    return divide_supported(moment, weights.sum(-1), supported)


def divide_supported(moment: torch.Tensor, total: torch.Tensor, supported: torch.Tensor) -> torch.Tensor:
    """``moment [..., 2] / total [...]`` on supported frames, ``moment / 1`` elsewhere."""
    safe = torch.where(supported, total, torch.ones_like(total))
    return moment / safe[..., None]
