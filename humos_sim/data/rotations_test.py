import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from humos_sim.data import rotations as r


def _random_rotations(n, seed=0):
    return Rotation.random(n, random_state=seed).as_matrix()


def test_elementary_rotations_are_right_handed():
    assert np.allclose(r.rot_z(np.pi / 2) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(r.rot_x(np.pi / 2) @ [0, 1, 0], [0, 0, 1])
    assert np.allclose(r.rot_y(np.pi / 2) @ [0, 0, 1], [1, 0, 0])


def test_axis_angle_matches_scipy_and_round_trips():
    aa = Rotation.random(200, random_state=1).as_rotvec()
    R = r.axis_angle_to_matrix(aa)
    assert np.allclose(R, Rotation.from_rotvec(aa).as_matrix(), atol=1e-12)
    assert np.allclose(r.matrix_to_axis_angle(R), aa, atol=1e-9)


def test_axis_angle_small_and_near_pi():
    tiny = np.array([[1e-9, -2e-9, 3e-9], [0.0, 0.0, 0.0]])
    assert np.allclose(r.axis_angle_to_matrix(tiny), Rotation.from_rotvec(tiny).as_matrix(), atol=1e-15)
    assert np.allclose(r.matrix_to_axis_angle(r.axis_angle_to_matrix(tiny)), tiny, atol=1e-15)
    near_pi = np.array([[0.0, 0.0, np.pi - 1e-7], [np.pi, 0.0, 0.0]])
    back = r.axis_angle_to_matrix(r.matrix_to_axis_angle(r.axis_angle_to_matrix(near_pi)))
    assert np.allclose(back, r.axis_angle_to_matrix(near_pi), atol=1e-9)


def test_quaternions_wxyz_match_scipy():
    R = _random_rotations(100, seed=2)
    q = r.matrix_to_quaternion(R)
    assert np.all(q[:, 0] >= 0)
    xyzw = Rotation.from_matrix(R).as_quat()
    xyzw = np.where(xyzw[:, 3:] < 0, -xyzw, xyzw)
    assert np.allclose(q, xyzw[:, [3, 0, 1, 2]], atol=1e-12)
    assert np.allclose(r.quaternion_to_matrix(q), R, atol=1e-12)
    assert np.allclose(r.quaternion_to_matrix(3.0 * q), R, atol=1e-12)  # normalises


def test_quaternion_of_half_turns():
    R = np.stack([np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])])
    assert np.allclose(r.quaternion_to_matrix(r.matrix_to_quaternion(R)), R, atol=1e-12)


def test_slerp_endpoints_midpoint_and_matrix_form_agree():
    R0, R1 = _random_rotations(2, seed=3)
    q0, q1 = r.matrix_to_quaternion(R0), r.matrix_to_quaternion(R1)
    for t in (0.0, 0.3, 1.0):
        via_q = r.quaternion_to_matrix(r.quaternion_slerp(q0, q1, t))
        assert np.allclose(via_q, r.matrix_slerp(R0, R1, t), atol=1e-12)
    assert np.array_equal(r.matrix_slerp(R0, R1, 0.0), R0 @ np.eye(3))
    mid = r.matrix_slerp(R0, R1, 0.5)
    assert np.isclose(r.geodesic_angle(R0, mid), r.geodesic_angle(R0, R1) / 2, atol=1e-12)


def test_rotation_power_thirds_multiply_back():
    R = _random_rotations(50, seed=4)
    third = r.rotation_power(R, np.full(50, 1 / 3))
    assert np.allclose(third @ third @ third, R, atol=1e-12)


def test_rotation_checks():
    R = _random_rotations(5, seed=5)
    assert r.is_rotation(R).all()
    assert not r.is_rotation(np.diag([-1.0, 1, 1]))  # reflection: det -1
    assert not r.is_rotation(1.001 * np.eye(3))


def test_6d_uses_first_two_columns_and_round_trips():
    R = _random_rotations(1000, seed=6)
    d6 = r.matrix_to_rotation_6d(R)
    assert np.array_equal(d6[:, :3], R[:, :, 0]) and np.array_equal(d6[:, 3:], R[:, :, 1])
    assert np.abs(r.rotation_6d_to_matrix(d6) - R).max() < 1e-6


def test_6d_gram_schmidt_returns_rotations_from_noisy_input():
    d6 = np.random.default_rng(7).normal(size=(100, 6))
    R = r.rotation_6d_to_matrix(d6)
    assert r.is_rotation(R, 1e-12).all()
    assert np.allclose(R[:, :, 0], d6[:, :3] / np.linalg.norm(d6[:, :3], axis=-1, keepdims=True))


def test_torch_versions_match_numpy_and_have_gradients():
    aa = Rotation.random(20, random_state=8).as_rotvec()
    aa[0] = 0.0
    t = torch.tensor(aa, requires_grad=True)
    R = r.axis_angle_to_matrix(t)
    assert torch.allclose(R, torch.tensor(r.axis_angle_to_matrix(aa)), atol=1e-12)
    R.sum().backward()
    assert torch.isfinite(t.grad).all()
    d6 = r.matrix_to_rotation_6d(R.detach())
    assert (r.rotation_6d_to_matrix(d6) - R.detach()).abs().max() < 1e-6
    d32 = torch.randn(4, 7, 6, dtype=torch.float32)
    R32 = r.rotation_6d_to_matrix(d32)
    assert R32.dtype == torch.float32 and R32.shape == (4, 7, 3, 3)


@pytest.mark.parametrize("fn", [r.quaternion_to_matrix])
def test_zero_quaternion_is_rejected(fn):
    with pytest.raises(ValueError):
        fn(np.zeros(4))


def test_shortest_rotation_takes_a_onto_b_by_the_least_angle():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    a[0], b[0] = [1.0, 0.0, 0.0], [-2.0, 0.0, 0.0]  # opposite: a half turn
    a[1], b[1] = [0.0, 0.0, 1.0], [0.0, 0.0, 3.0]  # parallel: identity
    R = r.shortest_rotation(a, b)
    unit = b / np.linalg.norm(b, axis=-1, keepdims=True)
    assert np.abs(np.einsum("nij,nj->ni", R, a / np.linalg.norm(a, axis=-1, keepdims=True)) - unit).max() < 1e-12
    assert r.is_rotation(R).all() and np.allclose(R[1], np.eye(3))
    cos = (a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    assert np.allclose(r.geodesic_angle(np.eye(3), R), np.arccos(np.clip(cos, -1, 1)))
    assert np.allclose(r.shortest_rotation([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), np.eye(3))


def test_snap_to_axis():
    assert np.array_equal(r.snap_to_axis([0.1, -0.9, 0.2], "up"), [0.0, -1.0, 0.0])
    assert np.array_equal(r.snap_to_axis([-0.95, 0.0, 0.1], "left", exclude=2), [-1.0, 0.0, 0.0])
    with pytest.raises(r.InputError, match="up: cannot tell the axis"):
        r.snap_to_axis([1.0, 1.0, 0.5], "up")
