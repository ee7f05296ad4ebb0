"""Kinematic physics metrics of a motion on a body (HUMOS §4, Tab. 1; docs/design.md, Physics terms).

Five numbers per clip, with the PhysDiff definitions as the HUMOS code computes them
(docs/design.md); z_min is the height of the lowest mesh vertex of a frame:

- **Penetrate (cm)**: mean |z_min| over the frames with z_min < -CONTACT_TOL.
- **Float (cm)**: mean z_min over the frames with z_min >= CONTACT_TOL.
- **Skate (%)**: share of adjacent frame pairs in which the foot joints (ankles and feet)
  that are in contact, below FOOT_CONTACT_HEIGHT in both frames, have a non-zero average
  horizontal velocity (PhysDiff: "non-zero average velocity"; numerically, above
  SKATE_SPEED_TOL).
- **Dyn. Stability (%)**: share of the interior frames 1..T-2 (where the ZMP is defined)
  whose ZMP lies strictly inside the base of support (BoS): the convex hull (scipy) of the
  ground-plane positions of the vertices lower than BOS_HEIGHT that move less than
  BOS_MAX_STEP per frame. Frames with no such vertex, or with an undefined ZMP (free fall),
  count as unstable. A degenerate BoS (one point, or collinear points: a segment) has no
  interior, so its frames are unstable too.
- **BoS Dist (cm)**: mean distance from the ZMP to the BoS over the frames where the ZMP
  lies outside it (a degenerate BoS measures to its point or segment); frames without a
  BoS or a ZMP have no distance and are left out.

Clips aggregate by pooling their frames (:func:`aggregate`), so a long clip weighs more
than a short one. The convex hull is computed per frame in Python: this is the evaluator,
not a training hot path; everything else is vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from scipy.spatial import ConvexHull, QhullError

from humos_sim.body.model import Body
from humos_sim.data.motion import Motion
from humos_sim.physics.cop import center_of_pressure
from humos_sim.physics.losses import FOOT_CONTACT_HEIGHT
from humos_sim.physics.zmp import zmp
from humos_sim.skeleton import FOOT_JOINTS

CONTACT_TOL = 0.005  # m, PhysDiff/HUMOS metrics (docs/design.md): Penetrate/Float tolerance
# m/s, ours: PhysDiff counts any "non-zero average velocity" of contacting feet as skating;
# 1 mm/s is a numerical zero (float32 positions 10 m from the origin jitter ~1e-5 m/s).
SKATE_SPEED_TOL = 1e-3
BOS_HEIGHT = 0.05  # m, HUMOS code (docs/design.md): BoS vertices are lower than 5 cm ...
BOS_MAX_STEP = 0.02  # m per frame, HUMOS code (docs/design.md): ... and move less than 2 cm/frame
COLLINEAR_TOL = 1e-6  # m, ours: support points within 1 um (RMS) of a line form a segment
METRIC_KEYS = ("penetrate_cm", "float_cm", "skate_pct", "dyn_stability_pct", "bos_dist_cm")


@dataclass(frozen=True)
class ClipMetrics:
    """Per-frame evidence of one clip; :meth:`summary` turns it into the five metrics."""

    lowest: np.ndarray
    """[T] height of the lowest vertex (m)."""
    skating: np.ndarray
    """[T-1] bool: the contacting foot joints skate between frames t and t+1."""
    zmp: np.ndarray
    """[T-2, 2] ZMP of the interior frames (m)."""
    zmp_valid: np.ndarray
    """[T-2] bool: the ZMP is defined (not free fall)."""
    cop: np.ndarray
    """[T-2, 2] estimated CoP of the interior frames (HUMOS weights; m)."""
    supported: np.ndarray
    """[T-2] bool: the CoP estimate has ground support."""
    has_bos: np.ndarray
    """[T-2] bool: some vertex is low and slow enough to support."""
    stable: np.ndarray
    """[T-2] bool: ZMP strictly inside the BoS."""
    bos_distance: np.ndarray
    """[T-2] distance from the ZMP to the BoS (m): 0 inside, NaN without BoS or ZMP."""

    def summary(self) -> dict[str, float]:
        """The five metrics of this clip (keys ``METRIC_KEYS``)."""
        return summarize(self.lowest, self.skating, self.stable, self.bos_distance)


def _mean_or_zero(values: np.ndarray) -> float:
    return float(values.mean()) if values.size else 0.0


def summarize(
    lowest: np.ndarray, skating: np.ndarray, stable: np.ndarray, bos_distance: np.ndarray
) -> dict[str, float]:
    """The five metrics from per-frame evidence (see the module docstring).

    A metric with no frame to average over (e.g. Penetrate of a clip that never
    penetrates) is 0.
    """
    outside = np.isfinite(bos_distance) & ~stable
    return {
        "penetrate_cm": 100.0 * _mean_or_zero(-lowest[lowest < -CONTACT_TOL]),
        "float_cm": 100.0 * _mean_or_zero(lowest[lowest >= CONTACT_TOL]),
        "skate_pct": 100.0 * _mean_or_zero(skating.astype(np.float64)),
        "dyn_stability_pct": 100.0 * _mean_or_zero(stable.astype(np.float64)),
        "bos_dist_cm": 100.0 * _mean_or_zero(bos_distance[outside]),
    }


def aggregate(clips: Sequence[ClipMetrics]) -> dict[str, float]:
    """The five metrics over several clips, pooling their frames."""
    if not clips:
        raise ValueError("aggregate needs at least one clip")
    return summarize(
        np.concatenate([c.lowest for c in clips]),
        np.concatenate([c.skating for c in clips]),
        np.concatenate([c.stable for c in clips]),
        np.concatenate([c.bos_distance for c in clips]),
    )


def foot_skating(
    joints: np.ndarray,
    fps: float,
    *,
    foot_joints: tuple[int, ...] = FOOT_JOINTS,
    contact_height: float | np.ndarray = FOOT_CONTACT_HEIGHT,
    speed_tol: float = SKATE_SPEED_TOL,
) -> np.ndarray:
    """Skating flag per adjacent frame pair, ``joints [T, J, 3] -> [T-1]`` bool.

    A pair skates when at least one foot joint is below ``contact_height`` in both
    frames and the mean horizontal speed of those joints exceeds ``speed_tol``.
    """
    feet = joints[:, list(foot_joints), :]
    low = feet[..., 2] < contact_height
    contact = low[1:] & low[:-1]
    speed = np.linalg.norm(feet[1:, :, :2] - feet[:-1, :, :2], axis=-1) * fps
    count = contact.sum(-1)
    mean_speed = np.where(contact, speed, 0.0).sum(-1) / np.maximum(count, 1)
    return (count > 0) & (mean_speed > speed_tol)


def support_points(vertices: np.ndarray) -> list[np.ndarray]:
    """Ground-plane positions of the BoS vertices of each interior frame.

    Args:
        vertices: ``[T, V, 3]``.

    Returns:
        T-2 arrays ``[K_t, 2]``: vertices lower than BOS_HEIGHT whose central-difference
        displacement (x[t+1] - x[t-1]) / 2 is below BOS_MAX_STEP.
    """
    step = np.linalg.norm(vertices[2:] - vertices[:-2], axis=-1) / 2.0
    mid = vertices[1:-1]
    mask = (mid[..., 2] < BOS_HEIGHT) & (step < BOS_MAX_STEP)
    return [frame[m, :2] for frame, m in zip(mid, mask)]


def _segment_distance(query: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distance from ``query [2]`` to the segments ``start[k] -> end[k]`` (``[K, 2]``)."""
    edge = end - start
    length2 = np.einsum("ki,ki->k", edge, edge)
    along = np.einsum("ki,ki->k", query - start, edge) / np.where(length2 > 0, length2, 1.0)
    closest = start + np.clip(along, 0.0, 1.0)[:, None] * edge
    return np.linalg.norm(query - closest, axis=-1)


def _principal_segment(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End points of the extent of ``points`` along their principal direction."""
    center = points.mean(0)
    _, _, vt = np.linalg.svd(points - center, full_matrices=False)
    along = (points - center) @ vt[0]
    return center + along.min() * vt[0], center + along.max() * vt[0]


def bos_relation(points: np.ndarray, query: np.ndarray) -> tuple[bool, float]:
    """Where ``query [2]`` lies relative to the convex hull of ``points [K, 2]``.

    Returns:
        ``(strictly_inside, distance)``: distance 0 when strictly inside, else the
        distance to the hull boundary (or to the point / segment of a degenerate hull).
        ``(False, nan)`` when there are no points.
    """
    if len(points) == 0:
        return False, float("nan")
    points = np.unique(points, axis=0)
    centered = points - points.mean(0)
    spread = np.linalg.svd(centered, compute_uv=False) / np.sqrt(len(points))
    if len(points) < 3 or spread[1] < COLLINEAR_TOL:
        start, end = _principal_segment(points)
        return False, float(_segment_distance(query, start[None], end[None])[0])
    try:
        hull = ConvexHull(points)
    except QhullError:
        start, end = _principal_segment(points)
        return False, float(_segment_distance(query, start[None], end[None])[0])
    signed = hull.equations[:, :2] @ query + hull.equations[:, 2]
    if signed.max() < 0.0:
        return True, 0.0
    edges = points[hull.simplices]
    return False, float(_segment_distance(query, edges[:, 0], edges[:, 1]).min())


def _as_numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().double().numpy()
    return np.asarray(x, dtype=np.float64)


def clip_metrics(
    vertices,
    joints,
    points,
    masses,
    fps: float,
    *,
    variant: str = "standard",
    contact_height=FOOT_CONTACT_HEIGHT,
) -> ClipMetrics:
    """Per-frame metric evidence of one clip.

    Args:
        vertices: ``[T, V, 3]`` posed mesh vertices (m), T >= 3 (numpy or torch).
        joints: ``[T, 22, 3]`` posed joints (m).
        points, masses: ZMP mass model, ``[T, N, 3]`` and ``[N]``: the vertices with
            ``Body.vertex_masses``, or ``Body.posed_mass_points`` with
            ``Body.mass_point_masses.reshape(132)``.
        fps: frame rate of the clip.
        variant: ZMP variant, ``"standard"`` or ``"humos"`` (humos_sim.physics.zmp).
    """
    verts = _as_numpy(vertices)
    joints = _as_numpy(joints)
    if verts.ndim != 3 or verts.shape[0] < 3:
        raise ValueError(f"vertices must be [T>=3, V, 3], got {verts.shape}")
    result = zmp(
        torch.as_tensor(_as_numpy(points)), torch.as_tensor(_as_numpy(masses)), fps, variant=variant
    )
    cop, supported = center_of_pressure(torch.as_tensor(verts[1:-1]))
    zmp_xy, zmp_valid = result.zmp.numpy(), result.valid.numpy()
    support = support_points(verts)
    relations = [bos_relation(pts, q) for pts, q in zip(support, zmp_xy)]
    inside = np.array([r[0] for r in relations], dtype=bool) & zmp_valid
    distance = np.where(zmp_valid, np.array([r[1] for r in relations]), np.nan)
    return ClipMetrics(
        lowest=verts[..., 2].min(-1),
        skating=foot_skating(joints, fps, contact_height=_as_numpy(contact_height)),
        zmp=zmp_xy,
        zmp_valid=zmp_valid,
        cop=cop.numpy(),
        supported=supported.numpy(),
        has_bos=np.array([len(p) > 0 for p in support], dtype=bool),
        stable=inside,
        bos_distance=distance,
    )


def motion_metrics(motion: Motion, body: Body, *, variant: str = "standard",
                   mass_model: str = "vertices") -> ClipMetrics:
    """:class:`ClipMetrics` of ``motion`` (a Motion) posed on ``body`` (a Body).

    ``mass_model``: ``"vertices"`` (HUMOS's vertex masses) or ``"segments"`` (the six-point
    segment masses the MJCF carries). Foot contact is relative to each foot joint's rest height
    (``Body.foot_contact_heights``).
    """
    if mass_model not in ("vertices", "segments"):
        raise ValueError(f"mass_model: expected 'vertices' or 'segments', got {mass_model!r}")
    with torch.no_grad():
        posed = body.pose(
            torch.tensor(motion.root_translation, dtype=body.rest_joints.dtype),
            torch.tensor(motion.rotations, dtype=body.rest_joints.dtype),
        )
        if mass_model == "vertices":
            points, masses = posed.vertices, body.vertex_masses
        else:
            points, masses = body.posed_mass_points(posed), body.mass_point_masses.reshape(-1)
        return clip_metrics(posed.vertices, posed.joints, points, masses, motion.fps, variant=variant,
                            contact_height=body.foot_contact_heights())
