"""Reference trajectories: a Motion as the humanoid's qpos/qvel/qacc at the physics rate.

A ``Reference`` is a motion grounded for one body (its lowest posed mesh vertex over the
sequence at z = 0), resampled at the simulation step (slerp per joint, linear root
translation; ``humos_sim.data.preprocess.interpolate``) and converted to the humanoid's qpos
layout (``mjcf.convert``). Velocities and accelerations are central finite differences at the
motion's own frame rate (one-sided at the ends), linearly interpolated to the physics rate, so
velocity targets stay continuous across frames. They follow MuJoCo's free-joint convention:
``qvel[0:3]`` is the pelvis' linear velocity in the world frame and ``qvel[3:6]`` its angular
velocity in the pelvis (body) frame (MuJoCo documentation, "Floating objects"); hinges follow.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from humos_sim.body import Body
from humos_sim.data.motion import Motion, forward_kinematics, global_rotations
from humos_sim.data.preprocess import heading_angle, translate
from humos_sim.data.rotations import matrix_to_quaternion, rot_z
from humos_sim.errors import InputError
from humos_sim.skeleton import JOINT_NAMES, NUM_JOINTS
from mjcf.convert import HINGE_QPOS, NQ
from mjcf.humanoid import EULER_ORDER

POSE_CHUNK = 512  # frames per matrix product when measuring the lowest vertex (bounds memory; our choice)


# ---- data in: grounding ---------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Skinning:
    """A body's linear blend skinning as numpy arrays, prepared for finding the lowest vertex.

    Segment j maps a rest point x to G_j x + o_j, so a vertex's height is
    z_v = sum_j w_vj (G_j[2] . v + o_j[2]). Vertices skinned to a single segment (weight 1) move
    rigidly with it; the others ("blended") are grouped by dominant segment.
    """

    weights: np.ndarray
    """(V, 22) skinning weights."""
    weighted: np.ndarray
    """(V, 66) weights times rest vertex: column 3 j + c is w_vj v_c."""
    rest_joints: np.ndarray
    """(22, 3)."""
    rigid_hulls: tuple[np.ndarray, ...]
    """Per segment, rest positions (h, 3) of the convex-hull vertices of its rigid vertices."""
    blended: tuple[np.ndarray, ...]
    """Vertex indices of each group of blended vertices (one group per dominant segment)."""
    blended_hulls: tuple[np.ndarray, ...]
    """Rest positions (h, 3) of each group's convex-hull vertices."""
    blended_bones: tuple[np.ndarray, ...]
    """Segments with a non-zero weight in each group."""

    @classmethod
    def of(cls, body: Body) -> "Skinning":
        weights = body.skin_weights.detach().cpu().numpy().astype(np.float64)
        verts = body.rest_vertices.detach().cpu().numpy().astype(np.float64)
        segment = body.vertex_segment.detach().cpu().numpy()
        rigid = weights.max(axis=1) == 1.0
        rigid_hulls = tuple(_hull(verts[rigid & (segment == j)]) for j in range(NUM_JOINTS))
        groups = [np.flatnonzero(~rigid & (segment == c)) for c in range(NUM_JOINTS)]
        groups = [g for g in groups if g.size]
        weighted = (weights[:, :, None] * verts[:, None, :]).reshape(len(verts), -1)
        return cls(weights, weighted, body.rest_joints.detach().cpu().numpy().astype(np.float64),
                   rigid_hulls, tuple(groups), tuple(_hull(verts[g]) for g in groups),
                   tuple(np.flatnonzero(weights[g].sum(0) > 0) for g in groups))

    def height_rows(self, root_translation: np.ndarray, rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per frame and segment the z row of the segment map: G_j[2] (T, 22, 3) and o_j[2] (T, 22)."""
        rot = np.asarray(rotations, dtype=np.float64)
        g = global_rotations(rot)
        joints = forward_kinematics(self.rest_joints, np.asarray(root_translation, dtype=np.float64), rot)
        row = g[:, :, 2, :]
        return row, joints[:, :, 2] - np.einsum("tjc,jc->tj", row, self.rest_joints)

    def heights(self, row: np.ndarray, offset: np.ndarray, vertices: np.ndarray | None = None) -> np.ndarray:
        """Exact skinned heights (T, n) of ``vertices`` (indices; all when None)."""
        sel = slice(None) if vertices is None else vertices
        factors = np.concatenate([offset, row.reshape(len(row), -1)], axis=1)  # (T, 88)
        return single_thread_matmul(factors, np.concatenate([self.weights[sel], self.weighted[sel]], axis=1).T)


# OpenBLAS runs a matrix product on several threads above M N K = 65536 x 4 multiply-adds
# (GEMM_MULTITHREAD_THRESHOLD, OpenBLAS interface/gemm.c); its spinning threads then compete
# with the rollout pool (measured here: a 100x88x743 product took 16 ms instead of 0.24 ms on
# two busy cores). Products are split into row blocks below that size.
BLAS_SINGLE_THREAD_MNK = 65536 * 4


def single_thread_matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for 2-D arrays, in row blocks small enough for OpenBLAS to stay on one thread."""
    rows = max(1, BLAS_SINGLE_THREAD_MNK // max(1, a.shape[1] * b.shape[1]))
    if a.shape[0] <= rows:
        return a @ b
    return np.concatenate([a[i:i + rows] @ b for i in range(0, a.shape[0], rows)])


def _hull(points: np.ndarray) -> np.ndarray:
    """The convex-hull vertices of a point set (all points when too few or flat for a hull)."""
    if len(points) < 5:
        return points
    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        return points


_SKINNING: dict[tuple, Skinning] = {}


def skinning(body: Body) -> Skinning:
    """The body's ``Skinning``, built once per identity, resolution and vertex count."""
    key = (body.identity.key(), body.resolution, int(body.rest_vertices.shape[0]))
    if key not in _SKINNING:
        _SKINNING[key] = Skinning.of(body)
    return _SKINNING[key]


def lowest_vertex_heights(body: Body, root_translation: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Height (T,) of the lowest vertex of the body posed by ``Body.pose``, every frame (exact)."""
    skin = skinning(body)
    out = []
    for start in range(0, len(rotations), POSE_CHUNK):
        row, offset = skin.height_rows(root_translation[start:start + POSE_CHUNK], rotations[start:start + POSE_CHUNK])
        out.append(skin.heights(row, offset).min(axis=1))
    return np.concatenate(out)


def _rigid_min(row: np.ndarray, offset: np.ndarray, hull: np.ndarray, bones) -> np.ndarray:
    """Per frame (T,) the lowest rigid image of points ``hull`` (h, 3) under any of ``bones``."""
    if not len(hull):
        return np.full(len(row), np.inf)
    out = np.empty(len(row))
    for start in range(0, len(row), POSE_CHUNK):  # bounds the (t, bones, h) temporary
        sel = slice(start, start + POSE_CHUNK)
        arms = row[sel][:, bones]  # (t, nb, 3)
        z = single_thread_matmul(arms.reshape(-1, 3), hull.T).reshape(arms.shape[0], arms.shape[1], -1)
        # min over the points first: adding a frame's bone offset after it is exact (rounding is monotone)
        out[sel] = (z.min(axis=2) + offset[sel][:, bones]).min(axis=1)
    return out


def lowest_vertex_height(body: Body, root_translation: np.ndarray, rotations: np.ndarray) -> float:
    """Height of the lowest posed vertex over the whole sequence (exact; equals
    ``lowest_vertex_heights(...).min()`` without skinning every vertex).

    A rigid vertex's height is its segment's rigid image, lowest over a point set at a convex
    hull vertex: that gives the rigid vertices' minimum exactly. A blended vertex is never lower
    than the lowest rigid image of its group's hull under any of its segments; only the
    (frame, group) pairs whose bound is under the rigid minimum are skinned exactly.
    """
    skin = skinning(body)
    row, offset = skin.height_rows(root_translation, rotations)
    best = min(float(_rigid_min(row, offset, hull, [j]).min()) for j, hull in enumerate(skin.rigid_hulls))
    for group, hull, bones in zip(skin.blended, skin.blended_hulls, skin.blended_bones):
        bound = _rigid_min(row, offset, hull, bones)
        frames = np.flatnonzero(bound < best)
        if frames.size:
            best = min(best, float(skin.heights(row[frames], offset[frames], group).min()))
    return best


def ground_motion(motion: Motion, body: Body) -> tuple[Motion, float]:
    """The motion shifted vertically so the body's lowest vertex over the sequence is at z = 0
    (as ``humos_sim.data.preprocess.ground``, ~20x faster), and the shift applied (m)."""
    shift = -lowest_vertex_height(body, motion.root_translation, motion.rotations)
    return translate(motion, (0.0, 0.0, shift)), shift


# ---- data in: motions for experiments -------------------------------------------------------
def hold_pose(motion: Motion, duration: float, frame: int = 0) -> Motion:
    """A static motion: ``motion``'s frame ``frame`` held for ``duration`` seconds at its fps."""
    if not duration > 0:
        raise InputError(f"field 'duration': expected a number > 0, got {duration!r}")
    if not -motion.num_frames <= frame < motion.num_frames:
        raise InputError(f"field 'frame': expected an index below {motion.num_frames}, got {frame}")
    count = int(round(duration * motion.fps)) + 1
    index = np.full(count, frame % motion.num_frames)
    return motion.replace(root_translation=motion.root_translation[index], rotations=motion.rotations[index],
                          name=f"{motion.name}@{frame % motion.num_frames}+hold{duration:g}s")


def repeat_cycles(motion: Motion, cycles: int) -> Motion:
    """A cyclic clip (last frame = first frame's pose, moved on) played ``cycles`` times.

    Every repetition starts on the previous one's last frame: rotated about z by the clip's
    heading change and moved by its horizontal root displacement; the shared frame is kept
    once. DeepMimic's looping clips ("Loop": "wrap": walk, run, ...) are of this kind.
    """
    if not isinstance(cycles, (int, np.integer)) or cycles < 1:
        raise InputError(f"field 'cycles': expected an integer >= 1, got {cycles!r}")
    if cycles == 1:
        return motion
    root0 = motion.root_translation[0]
    turn = rot_z(heading_angle(motion.rotations[-1, 0]) - heading_angle(motion.rotations[0, 0]))
    local = motion.root_translation[1:] - np.array([root0[0], root0[1], 0.0])
    roots, rots = [motion.root_translation], [motion.rotations]
    orientation = np.eye(3)  # of the next cycle relative to the first
    for _ in range(cycles - 1):
        orientation = turn @ orientation
        end = roots[-1][-1]
        roots.append(local @ orientation.T + np.array([end[0], end[1], 0.0]))
        rot = motion.rotations[1:].copy()
        rot[:, 0] = orientation @ rot[:, 0]
        rots.append(rot)
    return motion.replace(root_translation=np.concatenate(roots), rotations=np.concatenate(rots),
                          name=f"{motion.name}x{cycles}")


# ---- model: the reference state -------------------------------------------------------------
def root_angular_velocity(quat_wxyz: np.ndarray, h: float) -> np.ndarray:
    """Body-frame angular velocity (T, 3) of an orientation sequence (T, 4) sampled every ``h`` s.

    Central differences: (log(R_{t-1}^T R_t) + log(R_t^T R_{t+1})) / 2h, one-sided at the ends.
    Both logs are expressed in the body frame at t (a rotation's axis is its own fixed vector).
    """
    rot = Rotation.from_quat(np.concatenate([quat_wxyz[:, 1:], quat_wxyz[:, :1]], axis=1))
    step = (rot[:-1].inv() * rot[1:]).as_rotvec() / h  # (T-1, 3): frame t -> t+1
    out = np.empty((len(quat_wxyz), 3))
    out[0], out[-1] = step[0], step[-1]
    out[1:-1] = 0.5 * (step[:-1] + step[1:])
    return out


def qpos_velocity(qpos: np.ndarray, h: float) -> np.ndarray:
    """MuJoCo qvel (T, nq - 1) of a qpos sequence (T, nq) of the humanoid sampled every ``h`` s."""
    qvel = np.empty((qpos.shape[0], qpos.shape[1] - 1))
    qvel[:, :3] = np.gradient(qpos[:, :3], h, axis=0)
    qvel[:, 3:6] = root_angular_velocity(qpos[:, 3:7], h)
    qvel[:, 6:] = np.gradient(qpos[:, 7:], h, axis=0)
    return qvel


@dataclasses.dataclass(frozen=True, eq=False)
class Reference:
    """One motion as the humanoid's state every physics step (times k * dt, k = 0..nstep)."""

    name: str
    """Name of the source motion."""
    dt: float
    """Physics step (s)."""
    fps: float
    """Frame rate of the source motion (Hz)."""
    qpos: np.ndarray
    """(nstep + 1, nq) reference configuration at every step."""
    qvel: np.ndarray
    """(nstep + 1, nv) reference velocity (MuJoCo convention) at every step."""
    frame_steps: np.ndarray
    """(F,) step index nearest to each source frame's time f / fps."""
    frame_qpos: np.ndarray
    """(F, nq) reference configuration at the source frames."""
    frame_qvel: np.ndarray
    """(F, nv) reference velocity at the source frames."""
    frame_qacc: np.ndarray
    """(F, nv) reference acceleration at the source frames (differences of frame_qvel)."""
    ground_offset: float
    """Vertical shift (m) that grounded the motion for this body."""

    @property
    def nstep(self) -> int:
        return int(self.qpos.shape[0] - 1)

    @property
    def num_frames(self) -> int:
        return int(self.frame_steps.shape[0])

    @property
    def duration(self) -> float:
        return self.nstep * self.dt

    @property
    def frame_times(self) -> np.ndarray:
        """Simulation time (s) of each source frame (frame_steps * dt)."""
        return self.frame_steps * self.dt

    def at_steps(self, values: np.ndarray) -> np.ndarray:
        """Per-frame values (F, ...) linearly interpolated to every step (nstep + 1, ...)."""
        return frames_to_steps(values, self.frame_steps, self.nstep)


def frames_to_steps(values: np.ndarray, frame_steps: np.ndarray, nstep: int) -> np.ndarray:
    """Per-frame values (F, ...) at steps ``frame_steps``, linearly interpolated to 0..nstep
    (held constant outside the first and last frame step)."""
    steps = np.arange(nstep + 1)
    i0 = np.clip(np.searchsorted(frame_steps, steps, side="right") - 1, 0, len(frame_steps) - 2)
    span = np.maximum(frame_steps[i0 + 1] - frame_steps[i0], 1)
    alpha = np.clip((steps - frame_steps[i0]) / span, 0.0, 1.0).reshape((-1,) + (1,) * (values.ndim - 1))
    return (1.0 - alpha) * values[i0] + alpha * values[i0 + 1]


# Position of each axis letter and the parity of an intrinsic Tait-Bryan sequence.
_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def euler_from_matrix(rot: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Tait-Bryan angles (..., 3) of rotations (..., 3, 3), R = R_a R_b R_c for
    ``order`` = "abc" (scipy's upper-case convention: middle angle in [-pi/2, pi/2], the others
    in (-pi, pi]). Closed form: beta = asin(s R_ik), alpha = atan2(-s R_jk, R_kk),
    gamma = atan2(-s R_ij, R_ii), s = +1 for cyclic axis orders, -1 otherwise."""
    i, j, k = (_AXIS_INDEX[a] for a in order)
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    beta = np.arcsin(np.clip(s * rot[..., i, k], -1.0, 1.0))
    alpha = np.arctan2(-s * rot[..., j, k], rot[..., k, k])
    gamma = np.arctan2(-s * rot[..., i, j], rot[..., i, i])
    return np.stack([alpha, beta, gamma], axis=-1)


_ORDER_GROUPS: dict[str, np.ndarray] = {
    order: np.array([j for j in range(1, NUM_JOINTS) if EULER_ORDER[JOINT_NAMES[j]] == order])
    for order in sorted(set(EULER_ORDER.values()))
}
"""Non-root joints grouped by their hinge order (one vectorised Euler extraction per group)."""


def interpolate_qpos(motion: Motion, times: np.ndarray) -> np.ndarray:
    """The humanoid's qpos (n, nq) at ``times`` (inside the motion): root translation linear,
    every joint's rotation by slerp (shorter arc) between the neighbouring frames, hinge angles
    read off the slerped rotations (``mjcf.convert`` layout) and unwrapped in time, root
    quaternion sign kept continuous. Equals ``mjcf.convert.rotations_to_qpos`` of
    ``humos_sim.data.preprocess.interpolate`` to rounding, ~10x faster (no per-joint scipy calls)."""
    src = motion.times
    i0 = np.clip(np.searchsorted(src, times, side="right") - 1, 0, len(src) - 2)
    alpha = np.clip((times - src[i0]) / (src[i0 + 1] - src[i0]), 0.0, 1.0)[:, None, None]
    quat = matrix_to_quaternion(motion.rotations)  # (F, 22, 4) wxyz
    # slerp per segment between frames: angle and shorter-arc end computed once per frame pair
    q0, q1 = quat[:-1], quat[1:]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    theta = np.arccos(np.clip(np.abs(dot), 0.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-9  # nearly equal rotations: plain lerp (humos_sim.data.rotations.SMALL_ANGLE scale)
    safe = np.where(near, 1.0, sin)
    th, nr, sf = theta[i0], near[i0], safe[i0]
    w0 = np.where(nr, 1.0 - alpha, np.sin((1.0 - alpha) * th) / sf)
    w1 = np.where(nr, alpha, np.sin(alpha * th) / sf)
    q = w0 * q0[i0] + w1 * q1[i0]  # unit to rounding (sin-weighted slerp of unit quaternions)
    qpos = np.empty((len(times), NQ))
    a = alpha[:, 0]
    qpos[:, :3] = (1.0 - a) * motion.root_translation[i0] + a * motion.root_translation[i0 + 1]
    root = q[:, 0]
    if len(root) > 1:
        flips = np.cumprod(np.where(np.sum(root[1:] * root[:-1], -1) < 0, -1.0, 1.0))
        root[1:] *= flips[:, None]
    qpos[:, 3:7] = root
    for order, joints in _ORDER_GROUPS.items():
        angles = euler_from_quaternion(q[:, joints], order)  # (n, k, 3)
        for col, j in enumerate(joints):
            qpos[:, HINGE_QPOS[j]:HINGE_QPOS[j] + 3] = angles[:, col]
    if len(times) > 1:
        qpos[:, 7:] = _unwrap(qpos[:, 7:])
    return qpos


def _matrix_entry(q: np.ndarray, a: int, b: int) -> np.ndarray:
    """Entry (a, b) of the rotation matrix of unit quaternions (..., 4) wxyz."""
    v = q[..., 1:]
    if a == b:
        c, d = [k for k in range(3) if k != a]
        return 1.0 - 2.0 * (v[..., c] ** 2 + v[..., d] ** 2)
    sign = 1.0 if (a - b) % 3 == 1 else -1.0  # R_ab = 2 (v_a v_b +- w v_c), c the third axis
    c = 3 - a - b
    return 2.0 * (v[..., a] * v[..., b] + sign * q[..., 0] * v[..., c])


def euler_from_quaternion(q: np.ndarray, order: str) -> np.ndarray:
    """``euler_from_matrix`` of unit quaternions (..., 4) wxyz, from the five matrix entries it
    reads."""
    i, j, k = (_AXIS_INDEX[a] for a in order)
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    beta = np.arcsin(np.clip(s * _matrix_entry(q, i, k), -1.0, 1.0))
    alpha = np.arctan2(-s * _matrix_entry(q, j, k), _matrix_entry(q, k, k))
    gamma = np.arctan2(-s * _matrix_entry(q, i, j), _matrix_entry(q, i, i))
    return np.stack([alpha, beta, gamma], axis=-1)


def _unwrap(angles: np.ndarray) -> np.ndarray:
    """``np.unwrap`` along time (axis 0): whole turns removed from steps larger than pi."""
    turns = np.rint(np.diff(angles, axis=0) / (2 * np.pi))
    if not turns.any():
        return angles
    out = angles.copy()
    out[1:] -= 2 * np.pi * np.cumsum(turns, axis=0)
    return out


def build_reference(motion: Motion, body: Body, dt: float, ground: bool = True) -> Reference:
    """The motion as a reference for ``body``'s humanoid at physics step ``dt`` (s)."""
    if not 0 < dt <= 0.01:
        raise InputError(f"field 'dt': expected a physics step in (0, 0.01] s, got {dt!r}")
    offset = 0.0
    if ground:
        motion, offset = ground_motion(motion, body)
    nstep = int(round(motion.duration / dt))
    if nstep < 1:
        raise InputError(f"motion {motion.name!r} lasts {motion.duration:.4f} s: shorter than one physics step")
    qpos = interpolate_qpos(motion, np.minimum(np.arange(nstep + 1) * dt, motion.duration))
    frame_qpos = interpolate_qpos(motion, motion.times)
    h = 1.0 / motion.fps
    frame_qvel = qpos_velocity(frame_qpos, h)
    frame_qacc = np.gradient(frame_qvel, h, axis=0)
    frame_steps = np.minimum(np.round(motion.times / dt).astype(np.int64), nstep)
    return reference_from(dict(name=motion.name, dt=float(dt), fps=motion.fps, qpos=qpos, frame_steps=frame_steps,
                               frame_qpos=frame_qpos, frame_qvel=frame_qvel, frame_qacc=frame_qacc,
                               ground_offset=offset))


def reference_from(fields: dict) -> Reference:
    """The Reference of all its fields but ``qvel``, the frame velocities interpolated to every
    step (``without_step_velocity`` inverts it: half a reference's bytes, to send one between
    processes)."""
    nstep = len(fields["qpos"]) - 1
    return Reference(**fields, qvel=frames_to_steps(fields["frame_qvel"], fields["frame_steps"], nstep))


def without_step_velocity(ref: Reference) -> dict:
    """``reference_from``'s fields of a reference."""
    return {f.name: getattr(ref, f.name) for f in dataclasses.fields(ref) if f.name != "qvel"}
