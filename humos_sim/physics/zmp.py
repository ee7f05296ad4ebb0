"""Centre of mass and zero-moment point of a body of point masses (HUMOS §3.4, eqs. 3-5).

All functions are torch, differentiable, batched over any leading dimensions, and work
in float32/float64 on CPU and CUDA. Frames are on the third-last axis of point arrays
(``[..., T, N, 3]``); Z is up and the ground is the plane z = 0 (docs/design.md, Conventions).

The ZMP follows docs/design.md (Physics terms). With n = (0, 0, 1), gravity vector
g_vec = (0, 0, -g), total mass M, CoM G and its ground projection P::

    F   = M (g_vec - a_G)                      inertia + gravity force
    Hd  = sum_i (x_i - G) x m_i a_i             rate of angular momentum about G
    M_P = PG x M g_vec - PG x M a_G - Hd        moment about P
    Z   = P + (n x M_P) / (F . n)

which expands to

    x_zmp = x_G - (M z_G ax_G + Hd_y) / (M (g + az_G))
    y_zmp = y_G - (M z_G ay_G - Hd_x) / (M (g + az_G)).

``variant="humos"`` reproduces the published HUMOS computation: HUMOS eq. 3 as printed,
``Z = P - (n x M)/(F . n)``, evaluated with an upward gravity vector (0, 0, +g). The
horizontal sign comes out right but the denominator becomes M (g - az_G): it is wrong
whenever the CoM accelerates vertically and singular at az_G = +g.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from humos_sim.constants import GRAVITY

# The published HUMOS code uses the same magnitude here: docs/design.md reports g_vec = (0, 0, +9.8)
# for it, which could not be checked against the code (not in the reference index), so the
# "humos" variant reproduces only its sign error; pass ``gravity=9.8`` to match that report.
FREE_FALL_FRACTION = 0.05  # ours: F.n below 5 % of body weight counts as (near) free fall
VARIANTS = ("standard", "humos")


class ZMPResult(NamedTuple):
    """ZMP of the interior frames 1..T-2 and where it is defined."""

    zmp: torch.Tensor
    """[..., T-2, 2] ground-plane ZMP (x, y) in m."""
    valid: torch.Tensor
    """[..., T-2] bool: False where the vertical force is near zero (free fall) or, for
    ``variant="humos"``, where that variant's denominator is; zmp there is finite but
    meaningless (computed with a safe denominator)."""


def center_of_mass(points: torch.Tensor, masses: torch.Tensor) -> torch.Tensor:
    """Centre of mass of point masses.

    Args:
        points: ``[..., T, N, 3]`` positions in m.
        masses: ``[..., N]`` masses in kg (broadcast against the leading dims of points).

    Returns:
        ``[..., T, 3]`` centre of mass per frame.
    """
    total = masses.sum(-1)
    moment = torch.einsum("...tnk,...n->...tk", points, masses)
    return moment / total[..., None, None]


def central_acceleration(x: torch.Tensor, fps: float, dim: int) -> torch.Tensor:
    """Second central difference (x[t+1] - 2 x[t] + x[t-1]) fps^2 along ``dim``.

    Returns the interior frames 1..T-2 (length T-2 along ``dim``).
    """
    n = x.shape[dim]
    nxt, mid, prv = x.narrow(dim, 2, n - 2), x.narrow(dim, 1, n - 2), x.narrow(dim, 0, n - 2)
    return (nxt - 2.0 * mid + prv) * (fps * fps)


def com_dynamics(
    points: torch.Tensor, masses: torch.Tensor, fps: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """CoM, CoM acceleration and rate of angular momentum about the CoM, interior frames.

    The CoM acceleration is the mass-weighted mean of the point accelerations and the rate
    of angular momentum, sum_i (x_i - G) x m_i a_i, the antisymmetric part of
    sum_i m_i (x_i - G) a_i^T (one batched matrix product over the points, much faster
    than per-point cross products). Both are built from per-point differences, which
    keeps float32 accurate far from the origin (5 um ZMP error 20 m out, see the tests).

    Args:
        points: ``[..., T, N, 3]`` in m; masses: ``[..., N]`` in kg; fps: frame rate.

    Returns:
        ``(com, com_acc, hdot)``, each ``[..., T-2, 3]`` (m, m/s^2, N m).
    """
    mid = points[..., 1:-1, :, :]
    com = center_of_mass(mid, masses)
    accel = central_acceleration(points, fps, dim=-3)
    com_acc = torch.einsum("...tnk,...n->...tk", accel, masses) / masses.sum(-1)[..., None, None]
    arm = (mid - com[..., None, :]) * masses[..., None, :, None]
    moment = torch.einsum("...tni,...tnj->...tij", arm, accel)
    hdot = torch.stack(
        (
            moment[..., 1, 2] - moment[..., 2, 1],
            moment[..., 2, 0] - moment[..., 0, 2],
            moment[..., 0, 1] - moment[..., 1, 0],
        ),
        dim=-1,
    )
    return com, com_acc, hdot


def zmp(
    points: torch.Tensor,
    masses: torch.Tensor,
    fps: float,
    *,
    variant: str = "standard",
    gravity: float = GRAVITY,
) -> ZMPResult:
    """Zero-moment point of a body of point masses on the ground plane z = 0.

    Args:
        points: ``[..., T, N, 3]`` point-mass positions in m, T >= 3 (e.g. mesh vertices
            with ``Body.vertex_masses``, or ``Body.posed_mass_points``).
        masses: ``[..., N]`` point masses in kg.
        fps: frame rate of ``points``; accelerations are central differences.
        variant: ``"standard"`` (mechanically correct, denominator g + az) or ``"humos"``
            (the published HUMOS sign, denominator g - az); see the module docstring.
        gravity: gravity magnitude in m/s^2.

    Returns:
        :class:`ZMPResult` for the interior frames 1..T-2.
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if points.shape[-3] < 3:
        raise ValueError(f"zmp needs at least 3 frames, got {points.shape[-3]}")
    # Work relative to the ground position of one point of the clip (exact: the ZMP moves
    # with horizontal translations), so that float32 CoM sums stay at clip scale.
    origin = points[..., :1, :1, :].detach() * points.new_tensor((1.0, 1.0, 0.0))
    points = points - origin
    total = masses.sum(-1)[..., None]
    com, com_acc, hdot = com_dynamics(points, masses, fps)
    gx, gy, gz = com.unbind(-1)
    ax, ay, az = com_acc.unbind(-1)
    # Horizontal part of n x M_P, up to the sign carried by the denominator.
    num_x = total * gz * ax + hdot[..., 1]
    num_y = total * gz * ay - hdot[..., 0]
    vertical = gravity + az  # -(F . n) / M: what the ground must carry, per unit mass
    denom = vertical if variant == "standard" else gravity - az
    limit = FREE_FALL_FRACTION * gravity
    valid = (vertical > limit) & (denom.abs() > limit)
    safe = torch.where(valid, denom, torch.full_like(denom, gravity))
    scale = total * safe
    xy = torch.stack((gx - num_x / scale, gy - num_y / scale), dim=-1)
    return ZMPResult(xy + origin[..., 0, :, :2], valid)
