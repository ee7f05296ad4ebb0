"""The five kinematic metrics on constructed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from eval.metrics import (
    METRIC_KEYS,
    aggregate,
    bos_relation,
    clip_metrics,
    foot_skating,
    support_points,
)
from humos_sim.skeleton import FOOT_JOINTS, NUM_JOINTS

FPS = 20.0
T = 11


def square_foot(side: float = 0.2, n: int = 5) -> np.ndarray:
    """``[n*n, 3]`` vertices of a flat square [0, side]^2 at z = 0."""
    xs = np.linspace(0.0, side, n)
    return np.stack(np.meshgrid(xs, xs, np.zeros(1), indexing="ij"), -1).reshape(-1, 3)


def body(lift: float = 0.0, com_xy=(0.1, 0.1)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A static 'body': a square sole plus a column of vertices above ``com_xy``.

    Returns vertices ``[T, V, 3]``, ZMP points ``[T, 1, 3]`` (one 70 kg point at
    ``com_xy``, 1 m up: a static ZMP at ``com_xy``) and masses ``[1]``.
    """
    column = np.stack([np.full(8, com_xy[0]), np.full(8, com_xy[1]), np.linspace(0.3, 1.7, 8)], -1)
    verts = np.concatenate((square_foot(), column)) + np.array([0.0, 0.0, lift])
    points = np.array([[com_xy[0], com_xy[1], 1.0 + lift]])
    return np.repeat(verts[None], T, 0), np.repeat(points[None], T, 0), np.array([70.0])


def still_joints(height: float = 0.5) -> np.ndarray:
    joints = np.zeros((T, NUM_JOINTS, 3))
    joints[..., 2] = height
    return joints


def metrics_of(verts, points, masses, joints=None):
    joints = still_joints() if joints is None else joints
    return clip_metrics(verts, joints, points, masses, FPS)


def test_lifted_body_floats_10cm():
    out = metrics_of(*body(lift=0.10)).summary()
    assert set(out) == set(METRIC_KEYS)
    assert math.isclose(out["float_cm"], 10.0, abs_tol=1e-9)
    assert out["penetrate_cm"] == 0.0


def test_sunk_body_penetrates_3cm():
    out = metrics_of(*body(lift=-0.03)).summary()
    assert math.isclose(out["penetrate_cm"], 3.0, abs_tol=1e-9)
    assert out["float_cm"] == 0.0


def test_grounded_body_within_tolerance_neither_floats_nor_penetrates():
    for lift in (0.0, 0.004, -0.004):
        out = metrics_of(*body(lift=lift)).summary()
        assert out["penetrate_cm"] == 0.0 and out["float_cm"] == 0.0


def sliding_feet(speed: float, sliding_pairs: int, height: float = 0.01) -> np.ndarray:
    """Foot joints in contact, sliding along +x at ``speed`` for the first pairs, then planted."""
    joints = still_joints()
    steps = np.where(np.arange(T - 1) < sliding_pairs, speed / FPS, 0.0)
    x = np.concatenate(([0.0], np.cumsum(steps)))
    joints[:, list(FOOT_JOINTS), 0] = x[:, None]
    joints[:, list(FOOT_JOINTS), 2] = height
    return joints


def test_sliding_foot_skates_for_exactly_the_sliding_pairs():
    verts, points, masses = body()
    out = metrics_of(verts, points, masses, sliding_feet(0.3, sliding_pairs=4)).summary()
    assert math.isclose(out["skate_pct"], 40.0)
    lifted = sliding_feet(0.3, 10, height=0.05)
    assert metrics_of(verts, points, masses, lifted).summary()["skate_pct"] == 0


def test_skating_needs_contact_in_both_frames():
    joints = sliding_feet(0.3, sliding_pairs=10)
    joints[5, list(FOOT_JOINTS), 2] = 0.1  # lifted in frame 5: pairs (4,5) and (5,6) don't count
    flags = foot_skating(joints, FPS)
    assert flags.tolist() == [True] * 4 + [False, False] + [True] * 4
    # One contacting joint sliding is enough: the average is over contacting joints only.
    joints = sliding_feet(0.3, sliding_pairs=10)
    joints[:, list(FOOT_JOINTS[1:]), 2] = 0.2
    assert foot_skating(joints, FPS).all()


def test_zmp_inside_square_is_stable():
    out = metrics_of(*body(com_xy=(0.1, 0.07))).summary()
    assert out["dyn_stability_pct"] == 100.0
    assert out["bos_dist_cm"] == 0.0


@pytest.mark.parametrize(
    ("com_xy", "distance"),
    [((0.3, 0.1), 0.10), ((0.1, -0.05), 0.05), ((0.3, 0.3), math.hypot(0.1, 0.1))],
)
def test_zmp_outside_square_gives_its_distance(com_xy, distance):
    metrics = metrics_of(*body(com_xy=com_xy))
    out = metrics.summary()
    assert out["dyn_stability_pct"] == 0.0
    assert math.isclose(out["bos_dist_cm"], 100.0 * distance, rel_tol=1e-9)
    assert np.allclose(metrics.zmp, com_xy)


def test_flying_body_has_no_bos_and_is_unstable():
    metrics = metrics_of(*body(lift=0.3))
    out = metrics.summary()
    assert not metrics.has_bos.any()
    assert out["dyn_stability_pct"] == 0.0 and out["bos_dist_cm"] == 0.0


def test_fast_vertices_are_not_support():
    verts, _, _ = body()
    verts = verts.copy()
    verts[:, :25, 0] += np.arange(T)[:, None] * 0.05  # the sole slides 5 cm per frame
    assert all(len(p) == 0 for p in support_points(verts))


def test_degenerate_support():
    line = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])
    assert bos_relation(line, np.array([0.1, 0.03])) == (False, pytest.approx(0.03))
    assert bos_relation(line, np.array([0.25, 0.0])) == (False, pytest.approx(0.05))
    assert bos_relation(line, np.array([0.1, 0.0])) == (False, pytest.approx(0.0))
    point = np.array([[0.1, 0.1], [0.1, 0.1]])
    assert bos_relation(point, np.array([0.1, 0.4])) == (False, pytest.approx(0.3))
    assert bos_relation(np.zeros((0, 2)), np.zeros(2))[0] is False
    assert math.isnan(bos_relation(np.zeros((0, 2)), np.zeros(2))[1])


def test_aggregate_pools_frames():
    inside = metrics_of(*body(com_xy=(0.1, 0.1)))
    outside = metrics_of(*body(com_xy=(0.3, 0.1)))
    lifted = metrics_of(*body(lift=0.1))
    out = aggregate([inside, outside, lifted])
    assert math.isclose(out["dyn_stability_pct"], 100.0 / 3.0)
    assert math.isclose(out["bos_dist_cm"], 10.0)
    assert math.isclose(out["float_cm"], 10.0)


def test_accepts_torch_float32_and_rejects_short_clips():
    verts, points, masses = body(com_xy=(0.3, 0.1))
    out = clip_metrics(
        torch.tensor(verts, dtype=torch.float32),
        torch.tensor(still_joints(), dtype=torch.float32),
        torch.tensor(points, dtype=torch.float32),
        torch.tensor(masses, dtype=torch.float32),
        FPS,
    ).summary()
    assert math.isclose(out["bos_dist_cm"], 10.0, rel_tol=1e-5)
    with pytest.raises(ValueError, match="T>=3"):
        clip_metrics(verts[:2], still_joints()[:2], points[:2], masses, FPS)
