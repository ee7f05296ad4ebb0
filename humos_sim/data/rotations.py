"""Rotation helpers: axis-angle, quaternions (w, x, y, z), slerp, 6D (Zhou et al.).

Rotations are 3x3 matrices acting on column vectors (``v_world = R @ v_local``); batches
are leading dimensions (``[..., 3, 3]``). Quaternions are scalar-first ``(w, x, y, z)``,
as in DeepMimic's clip files.

Functions marked *numpy or torch* take and return either kind of array (torch keeps
autograd and device); the others are numpy only (data preprocessing runs on the CPU).
"""

from __future__ import annotations

import numpy as np
import torch

from humos_sim.errors import InputError

# Below this angle (rad) axis-angle conversions use Taylor series: sin(x)/x and
# (1 - cos x)/x^2 lose all precision near 0 in float64 (our choice, ~ cube root of eps).
SMALL_ANGLE = 1e-4
# Rotation matrices are accepted when orthonormal within this (our choice: far above float64
# round-off, far below any real rotation error; docs/motion.md).
ROTATION_TOL = 1e-4


def array_module(x):
    """The array module ``x`` belongs to: numpy, or torch for a tensor."""
    if isinstance(x, np.ndarray) or np.isscalar(x):
        return np

    return torch


def _cross(a, b):
    """Cross product over the last axis (numpy or torch)."""
    xp = array_module(a)
    return xp.stack(
        (
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ),
        -1,
    )


def _norm(v):
    """Euclidean norm over the last axis, keeping it (numpy or torch)."""
    return (v * v).sum(-1)[..., None] ** 0.5


# ---- elementary rotations -----------------------------------------------------------------
def rot_x(angle) -> np.ndarray:
    """Rotation about +x by ``angle`` radians (right-handed), shape ``angle.shape + (3, 3)``."""
    return _axis_rotation(angle, 0)


def rot_y(angle) -> np.ndarray:
    """Rotation about +y by ``angle`` radians."""
    return _axis_rotation(angle, 1)


def rot_z(angle) -> np.ndarray:
    """Rotation about +z by ``angle`` radians."""
    return _axis_rotation(angle, 2)


def _axis_rotation(angle, axis: int) -> np.ndarray:
    angle = np.asarray(angle, dtype=np.float64)
    aa = np.zeros(angle.shape + (3,))
    aa[..., axis] = angle
    return axis_angle_to_matrix(aa)


# ---- axis-angle -----------------------------------------------------------------------------
def axis_angle_to_matrix(aa):
    """Axis-angle vectors ``[..., 3]`` (angle = norm) to matrices ``[..., 3, 3]`` (Rodrigues).

    numpy or torch; smooth (and differentiable) at zero angle.
    """
    xp = array_module(aa)
    theta2 = (aa * aa).sum(-1)
    small = theta2 < SMALL_ANGLE**2
    theta = xp.where(small, xp.ones_like(theta2), theta2) ** 0.5
    a = xp.where(small, 1.0 - theta2 / 6.0, xp.sin(theta) / theta)
    b = xp.where(small, 0.5 - theta2 / 24.0, (1.0 - xp.cos(theta)) / (theta * theta))
    zero = xp.zeros_like(aa[..., 0])
    x, y, z = aa[..., 0], aa[..., 1], aa[..., 2]
    k = xp.stack(
        (
            xp.stack((zero, -z, y), -1),
            xp.stack((z, zero, -x), -1),
            xp.stack((-y, x, zero), -1),
        ),
        -2,
    )
    eye = xp.zeros_like(k) + _eye_like(xp, k)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def _eye_like(xp, k):
    if xp is np:
        return np.eye(3, dtype=k.dtype)
    return xp.eye(3, dtype=k.dtype, device=k.device)


def matrix_to_axis_angle(R: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` to axis-angle ``[..., 3]`` with angle in [0, pi]."""
    q = matrix_to_quaternion(R)
    return quaternion_to_axis_angle(q)


def quaternion_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[..., 4]`` (w, x, y, z) to axis-angle ``[..., 3]``, angle in [0, pi]."""
    q = np.asarray(q, dtype=np.float64)
    q = np.where(q[..., :1] < 0.0, -q, q)
    w, v = q[..., 0], q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    small = s < SMALL_ANGLE
    # angle / s -> 2 / w as s -> 0 (w -> 1).
    scale = np.where(small, 2.0 / np.where(small, w, 1.0), angle / np.where(small, 1.0, s))
    return v * scale[..., None]


# ---- quaternions (w, x, y, z) -----------------------------------------------------------
def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Quaternions ``[..., 4]`` (w, x, y, z; normalised here) to matrices ``[..., 3, 3]``."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-12) or not np.all(np.isfinite(n)):
        raise ValueError("quaternion with zero or non-finite norm")
    w, x, y, z = np.moveaxis(q / n, -1, 0)
    return np.stack(
        (
            np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)), -1),
            np.stack((2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)), -1),
            np.stack((2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)), -1),
        ),
        -2,
    )


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` to unit quaternions (w, x, y, z) with w >= 0.

    Shepperd's method: the largest of the four squared components picks the formula,
    so no division by a small number.
    """
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = np.stack(
        (
            np.stack((1 + trace, R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                      R[..., 1, 0] - R[..., 0, 1]), -1),
            np.stack((R[..., 2, 1] - R[..., 1, 2], 1 + m00 - m11 - m22,
                      R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]), -1),
            np.stack((R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0],
                      1 - m00 + m11 - m22, R[..., 1, 2] + R[..., 2, 1]), -1),
            np.stack((R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0],
                      R[..., 1, 2] + R[..., 2, 1], 1 - m00 - m11 + m22), -1),
        ),
        -2,
    )  # row k is 4 q_k q
    diag = np.stack((1 + trace, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22), -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quaternion_slerp(q0: np.ndarray, q1: np.ndarray, t) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions along the shorter arc."""
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = (q0 * q1).sum(-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    omega = np.arccos(dot)
    so = np.sin(omega)
    near = so < SMALL_ANGLE
    safe = np.where(near, 1.0, so)
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * omega) / safe)
    w1 = np.where(near, t, np.sin(t * omega) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# ---- matrix interpolation and powers ------------------------------------------------------
def matrix_slerp(R0: np.ndarray, R1: np.ndarray, t) -> np.ndarray:
    """Geodesic interpolation ``R0 exp(t log(R0^T R1))``; ``t`` broadcasts over ``[...]``.

    Equal to quaternion slerp along the shorter arc; ``t = 0`` returns ``R0`` exactly.
    """
    R0 = np.asarray(R0, dtype=np.float64)
    rel = matrix_to_axis_angle(np.swapaxes(R0, -1, -2) @ R1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    return R0 @ axis_angle_to_matrix(rel * t)


def rotation_power(R: np.ndarray, s) -> np.ndarray:
    """``R^s`` = the rotation about the same axis by ``s`` times the angle (angle in [0, pi])."""
    return axis_angle_to_matrix(matrix_to_axis_angle(R) * np.asarray(s, dtype=np.float64)[..., None])


def geodesic_angle(R0: np.ndarray, R1: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation taking ``R0`` to ``R1``."""
    return np.linalg.norm(matrix_to_axis_angle(np.swapaxes(R0, -1, -2) @ R1), axis=-1)


def shortest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotations [..., 3, 3] of least angle taking directions ``a`` [..., 3] onto ``b`` [..., 3]
    (identity where either is zero)."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    ok = (na > 1e-12) & (nb > 1e-12)
    a = a / np.where(ok, na, 1.0)[..., None]
    b = b / np.where(ok, nb, 1.0)[..., None]
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis, axis=-1), (a * b).sum(-1)
    unit = axis / np.maximum(s, 1e-300)[..., None]
    anti = ok & (s < 1e-12) & (c < 0)
    if np.any(anti):  # a half turn about any normal of a
        k = np.abs(a).argmin(-1)
        perp = np.cross(a, np.eye(3)[k])
        unit = np.where(anti[..., None], perp / np.linalg.norm(perp, axis=-1, keepdims=True), unit)
    angle = np.where(ok, np.arctan2(s, c), 0.0)
    return axis_angle_to_matrix(unit * angle[..., None])


AXIS_DOMINANCE = 0.7  # ours: a vector "along an axis" lies within ~45 degrees of it


def snap_to_axis(v: np.ndarray, what: str, exclude: int | None = None) -> np.ndarray:
    """The signed coordinate axis closest to ``v`` (not axis ``exclude``); ``InputError``
    naming ``what`` when ``v`` is not within ~45 degrees of one."""
    v = np.asarray(v, dtype=np.float64)
    a = np.abs(v)
    if exclude is not None:
        a[exclude] = -1.0
    k = int(a.argmax())
    if not a[k] >= AXIS_DOMINANCE * np.linalg.norm(v):
        raise InputError(f"{what}: cannot tell the axis (direction {np.round(v, 3).tolist()} is not close to one axis)")
    axis = np.zeros(3)
    axis[k] = np.sign(v[k])
    return axis


# ---- checks -----------------------------------------------------------------------------
def rotation_errors(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per matrix: max |R^T R - I| entry and |det R - 1| (both 0 for a rotation)."""
    R = np.asarray(R, dtype=np.float64)
    ortho = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    det = np.abs(np.linalg.det(R) - 1.0)
    return ortho, det


def is_rotation(R: np.ndarray, tol: float = ROTATION_TOL) -> np.ndarray:
    """Whether each ``[..., 3, 3]`` matrix is orthonormal with det +1 within ``tol``."""
    ortho, det = rotation_errors(R)
    return (ortho <= tol) & (det <= tol)


# ---- 6D representation (Zhou et al., CVPR 2019) ------------------------------------------
def matrix_to_rotation_6d(R):
    """Rotation matrices ``[..., 3, 3]`` to 6D ``[..., 6]``: first column, then second column.

    numpy or torch. (Zhou et al. keep two columns; pytorch3d keeps two rows instead.)
    """
    xp = array_module(R)
    return xp.concatenate((R[..., :, 0], R[..., :, 1]), -1)


def rotation_6d_to_matrix(d6):
    """6D ``[..., 6]`` to rotation matrices by Gram-Schmidt (Zhou et al.): numpy or torch.

    b1 = a1/|a1|, b2 = normalise(a2 - (b1.a2) b1), b3 = b1 x b2; R = [b1 b2 b3] (columns).
    """
    xp = array_module(d6)
    a1, a2 = d6[..., 0:3], d6[..., 3:6]
    b1 = a1 / _norm(a1)
    b2 = a2 - (b1 * a2).sum(-1)[..., None] * b1
    b2 = b2 / _norm(b2)
    b3 = _cross(b1, b2)
    return xp.stack((b1, b2, b3), -1)
