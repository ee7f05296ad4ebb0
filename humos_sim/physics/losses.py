"""Differentiable intuitive-physics and dynamic-stability losses (HUMOS §3.3-3.4).

Definitions (Z up, ground z = 0, SI units; every term is >= 0):

- ``penetrate``: per frame, the depth of the lowest vertex below the ground,
  max(-z_min, 0) (HUMOS §3.3 "distance of the lowest vertex below the ground").
- ``float_loss``: per frame, the height of the lowest vertex above the ground,
  max(z_min, 0) (HUMOS §3.3), counted only while the body is within ground-support range,
  z_min <= SUPPORT_HEIGHT (~25 cm, the range in which HUMOS §3.4 considers a body
  supported): frames of a jump or a flip are not pulled down. ``max_height=None``
  counts every frame.
- ``slide``: per adjacent frame pair and foot joint (ankles and feet,
  ``humos_sim.skeleton.FOOT_JOINTS``; HUMOS §3.3), the horizontal speed (m/s) of the joint
  while it is in contact, i.e. below FOOT_CONTACT_HEIGHT in both frames (docs/design.md).
- ``dynamic_stability``: per interior frame, Geman-McClure rho(||C_P - Z||) (HUMOS eq. 6),
  on frames with ground support (CoP mask) and a defined ZMP.

``reduction="mean"`` averages the per-frame terms over all frames (and foot joints for
``slide``), frames where a term is off counting as 0; ``reduction="none"`` returns them.
"""

from __future__ import annotations

import torch

from humos_sim.constants import GRAVITY
from humos_sim.physics.cop import ground_terms
from humos_sim.physics.pressure import SUPPORT_HEIGHT
from humos_sim.physics.zmp import zmp
from humos_sim.skeleton import FOOT_JOINTS

FOOT_CONTACT_HEIGHT = 0.015  # m, docs/design.md (PhysDiff/HUMOS): foot joint in contact below this
# Geman-McClure scale sigma of rho(r) = r^2 / (r^2 + sigma^2). Ours: the HUMOS value is not
# published in HUMOS and its code was not available; 0.1 m is about half a foot length,
# so CoP-ZMP gaps beyond a foot are treated as outliers (the robustness of HUMOS eq. 6).
GM_SCALE = 0.1  # m
SLIDE_EPS = 1e-6  # m/s, ours: smooths the speed norm at rest so its gradient stays finite
REDUCTIONS = ("mean", "none")


def _reduce(term: torch.Tensor, reduction: str) -> torch.Tensor:
    if reduction not in REDUCTIONS:
        raise ValueError(f"reduction must be one of {REDUCTIONS}, got {reduction!r}")
    return term.mean() if reduction == "mean" else term


def lowest_height(vertices: torch.Tensor) -> torch.Tensor:
    """Height of the lowest vertex per frame: ``[..., T, V, 3] -> [..., T]``."""
    return vertices[..., 2].amin(-1)


def penetration_term(lowest: torch.Tensor) -> torch.Tensor:
    """Per-frame penetration depth max(-z_min, 0) from the lowest heights ``[..., T]``."""
    return (-lowest).clamp(min=0.0)


def float_term(lowest: torch.Tensor, max_height: float | None = SUPPORT_HEIGHT) -> torch.Tensor:
    """Per-frame float height max(z_min, 0), zero above ``max_height`` (None: never)."""
    term = lowest.clamp(min=0.0)
    if max_height is None:
        return term
    return torch.where(lowest <= max_height, term, torch.zeros_like(term))


def penetrate(vertices: torch.Tensor, *, reduction: str = "mean") -> torch.Tensor:
    """L_penetrate of mesh vertices ``[..., T, V, 3]`` in m (see module docstring)."""
    return _reduce(penetration_term(lowest_height(vertices)), reduction)


def float_loss(
    vertices: torch.Tensor,
    *,
    max_height: float | None = SUPPORT_HEIGHT,
    reduction: str = "mean",
) -> torch.Tensor:
    """L_float of mesh vertices ``[..., T, V, 3]`` in m (see module docstring)."""
    return _reduce(float_term(lowest_height(vertices), max_height), reduction)


def slide(
    joints: torch.Tensor,
    fps: float,
    *,
    foot_joints: tuple[int, ...] = FOOT_JOINTS,
    contact_height: float = FOOT_CONTACT_HEIGHT,
    reduction: str = "mean",
) -> torch.Tensor:
    """L_slide: horizontal speed of foot joints in ground contact.

    Args:
        joints: ``[..., T, J, 3]`` joint positions in m (SMPL-22 order).
        fps: frame rate.
        foot_joints: indices of the foot joints (HUMOS §3.3: ankles and feet).
        contact_height: a joint is in contact below this height in both frames of a pair.
        reduction: ``"mean"`` or ``"none"`` (``[..., T-1, len(foot_joints)]`` in m/s).
    """
    feet = joints[..., list(foot_joints), :]
    low = feet[..., 2] < contact_height
    contact = low[..., 1:, :] & low[..., :-1, :]
    step = (feet[..., 1:, :, :2] - feet[..., :-1, :, :2]) * fps
    speed = torch.sqrt(step.square().sum(-1) + SLIDE_EPS**2) - SLIDE_EPS
    return _reduce(torch.where(contact, speed, torch.zeros_like(speed)), reduction)


def geman_mcclure(squared_residual: torch.Tensor, scale: float = GM_SCALE) -> torch.Tensor:
    """Geman-McClure penalty rho(r) = r^2 / (r^2 + scale^2), from r^2 (bounded by 1).

    Taking r^2 keeps it smooth at r = 0 (no norm to differentiate). This is the
    ``GMoF_unscaled`` form of the SMPLify-X / IPMAN code.
    """
    return squared_residual / (squared_residual + scale * scale)


def dynamic_stability(
    cop: torch.Tensor,
    zmp_xy: torch.Tensor,
    active: torch.Tensor,
    *,
    scale: float = GM_SCALE,
    reduction: str = "mean",
) -> torch.Tensor:
    """L_dyn = rho(||C_P - Z||) on active frames (HUMOS eq. 6).

    Args:
        cop: ``[..., F, 2]`` centre of pressure of the same frames as ``zmp_xy``
            (the interior frames 1..T-2 of the motion).
        zmp_xy: ``[..., F, 2]`` ZMP (``ZMPResult.zmp``).
        active: ``[..., F]`` bool, supported & ZMP valid; other frames count 0.
        scale: Geman-McClure scale in m.
        reduction: ``"mean"`` or ``"none"`` (``[..., F]``).
    """
    term = geman_mcclure((cop - zmp_xy).square().sum(-1), scale)
    return _reduce(torch.where(active, term, torch.zeros_like(term)), reduction)


def physics_losses(
    vertices: torch.Tensor,
    joints: torch.Tensor,
    fps: float,
    *,
    points: torch.Tensor,
    masses: torch.Tensor,
    variant: str = "standard",
    gravity: float = GRAVITY,
    gm_scale: float = GM_SCALE,
    contact_height=FOOT_CONTACT_HEIGHT,
    fused: bool | None = None,
) -> dict[str, torch.Tensor]:
    """All four losses of a posed motion, sharing the per-frame work (mean reduction).

    Args:
        vertices: ``[..., T, V, 3]`` mesh vertices (penetrate, float, CoP).
        joints: ``[..., T, 22, 3]`` joints (slide).
        fps: frame rate.
        points, masses: the ZMP mass model, ``[..., T, N, 3]`` and ``[..., N]``: the
            vertices with ``Body.vertex_masses`` (HUMOS §3.4) or the 132 segment mass
            points (``Body.posed_mass_points``; the same rigid-body ZMP, much cheaper).
        variant, gravity: passed to :func:`humos_sim.physics.zmp`.
        gm_scale: Geman-McClure scale of the dynamic-stability term.
        contact_height: foot-contact height of :func:`slide`, a float or a tensor broadcasting
            against ``[..., T-1, len(FOOT_JOINTS)]`` (e.g. each foot joint's rest height + tolerance).
        fused: lowest heights and CoP through the fused Triton kernels or the torch code
            (:func:`humos_sim.physics.cop.ground_terms`).

    Returns:
        ``{"penetrate", "float", "slide", "dynamic_stability"}`` scalar tensors.
    """
    lowest, cop, supported = ground_terms(vertices, fused=fused)
    result = zmp(points, masses, fps, variant=variant, gravity=gravity)
    active = supported[..., 1:-1] & result.valid
    return {
        "penetrate": penetration_term(lowest).mean(),
        "float": float_term(lowest).mean(),
        "slide": slide(joints, fps, contact_height=contact_height),
        "dynamic_stability": dynamic_stability(
            cop[..., 1:-1, :], result.zmp, active, scale=gm_scale
        ),
    }
