"""Preprocessing (HUMOS §3, §4.1): resample, canonicalise, mirror, fixed-length clips,
grounding for a body and HUMOS's ground-support filter.

The transforms take a ``Motion`` and return a new one. Grounding and the filter need a body:
anything with ``pose(root_translation, rotations) -> posed`` (``posed.vertices`` [T, V, 3])
and ``vertex_segment`` (V,) — ``humos_sim.body.Body`` (docs/CONTRACTS.md, posed with torch
tensors) or the light ``SkeletonBody`` below (numpy; rigid points on a joint skeleton).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import torch

from humos_sim.body.model import Body
from humos_sim.constants import LEARNING_FPS
from humos_sim.data.motion import Motion, forward_kinematics, global_rotations
from humos_sim.data.rotations import axis_angle_to_matrix, matrix_to_axis_angle, rot_z
from humos_sim.errors import InputError
from humos_sim.skeleton import FOOT_SEGMENTS, MIRROR, NUM_JOINTS

log = logging.getLogger(__name__)

CLIP_FRAMES = 200  # HUMOS §4.1: training sequence length T = 200
MAX_FOOT_HEIGHT = 0.20  # HUMOS §4.1: exclude sequences whose feet are > 20 cm above ground
# HUMOS drops sequences whose lowest vertex over all frames "is not grounded" without a
# number; we call a sequence grounded when that vertex is within 5 cm of z = 0 (our choice).
GROUNDED_TOL = 0.05
POSE_CHUNK = 256  # frames posed at a time when measuring heights (bounds memory, our choice)
# Reflection across the x = 0 plane (left side is +X, docs/CONTRACTS.md).
MIRROR_MATRIX = np.diag([-1.0, 1.0, 1.0])


# ---- time -----------------------------------------------------------------------------------
def interpolate(times: np.ndarray, root_translation: np.ndarray, rotations: np.ndarray,
                new_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample a motion given at increasing ``times`` at ``new_times`` (inside their range).

    Translation is interpolated linearly, rotations by slerp (geodesic, shorter arc) per
    joint; a sample that falls on a source frame returns it exactly.
    """
    times = np.asarray(times, dtype=np.float64)
    new_times = np.asarray(new_times, dtype=np.float64)
    if np.any(np.diff(times) <= 0.0):
        raise InputError("field 'times': expected strictly increasing frame times")
    span = times[-1] - times[0]
    if new_times.min() < times[0] - 1e-9 * span or new_times.max() > times[-1] + 1e-9 * span:
        raise InputError("field 'new_times': samples outside the motion's time range")
    i0 = np.clip(np.searchsorted(times, new_times, side="right") - 1, 0, len(times) - 2)
    alpha = np.clip((new_times - times[i0]) / (times[i0 + 1] - times[i0]), 0.0, 1.0)
    alpha = np.where(np.abs(alpha) < 1e-9, 0.0, alpha)
    exact_next = np.abs(alpha - 1.0) < 1e-9
    i0 = np.where(exact_next, i0 + 1, i0)
    alpha = np.where(exact_next, 0.0, alpha)
    i1 = np.minimum(i0 + 1, len(times) - 1)
    root = root_translation[i0] + alpha[:, None] * (root_translation[i1] - root_translation[i0])
    r0, r1 = rotations[i0], rotations[i1]
    rel = matrix_to_axis_angle(np.swapaxes(r0, -1, -2) @ r1)
    rot = r0 @ axis_angle_to_matrix(rel * alpha[:, None, None])
    return root, rot


def resample(motion: Motion, fps: float = LEARNING_FPS) -> Motion:
    """The motion at ``fps`` (any source rate): frames at k / fps within its duration."""
    if not fps > 0:
        raise InputError(f"field 'fps': expected a number > 0, got {fps!r}")
    if fps == motion.fps:
        return motion
    count = int(np.floor(motion.duration * fps + 1e-6)) + 1
    if count < 2:
        raise InputError(
            f"motion {motion.name!r} lasts {motion.duration:.3f} s: too short for 2 frames at {fps} fps"
        )
    root, rot = interpolate(motion.times, motion.root_translation, motion.rotations,
                            np.arange(count) / fps)
    return motion.replace(root_translation=root, rotations=rot, fps=float(fps))


# ---- space ----------------------------------------------------------------------------------
def heading_angle(root_rotation: np.ndarray) -> float:
    """Heading (rad about +z) of a pelvis orientation; 0 for the rest pose (facing -Y).

    Taken from the pelvis' lateral (+X, left) axis projected on the ground, or from its
    forward (-Y) axis when that projects longer (e.g. a body lying on its side). One of
    the two always projects to at least 1/sqrt(2), so the heading is always defined.
    """
    lateral = root_rotation[:, 0]
    forward = -root_rotation[:, 1]
    if np.hypot(lateral[0], lateral[1]) >= np.hypot(forward[0], forward[1]):
        return float(np.arctan2(lateral[1], lateral[0]))
    return float(np.arctan2(forward[0], -forward[1]))


def canonicalize(motion: Motion) -> Motion:
    """Remove the first frame's heading about z and move its root x, y to the origin (HUMOS §3).

    Idempotent: a canonical motion has heading 0 and root xy = 0 in its first frame.
    """
    turn = rot_z(-heading_angle(motion.rotations[0, 0]))
    offset = np.array([motion.root_translation[0, 0], motion.root_translation[0, 1], 0.0])
    root = (motion.root_translation - offset) @ turn.T
    rot = motion.rotations.copy()
    rot[:, 0] = turn @ rot[:, 0]
    return motion.replace(root_translation=root, rotations=rot)


def mirror(motion: Motion) -> Motion:
    """Left <-> right mirror image (HUMOS §4.1 augmentation) across the x = 0 plane.

    Joint j takes the rotation of its partner ``MIRROR[j]`` reflected as M R M with
    M = diag(-1, 1, 1); root x -> -x. On a left/right symmetric skeleton this reflects every
    joint position; applied twice it returns the input.
    """
    m = MIRROR_MATRIX
    rot = m @ motion.rotations[:, list(MIRROR)] @ m
    root = motion.root_translation @ m
    suffix = "+mirror"
    name = motion.name[: -len(suffix)] if motion.name.endswith(suffix) else motion.name + suffix
    return motion.replace(root_translation=root, rotations=rot, name=name)


def translate(motion: Motion, offset) -> Motion:
    """The motion moved by a constant world offset (3,)."""
    return motion.replace(root_translation=motion.root_translation + np.asarray(offset, dtype=np.float64))


# ---- fixed length ---------------------------------------------------------------------------
def pad_to_length(motion: Motion, frames: int) -> Motion:
    """Exactly ``frames`` frames: truncated, or padded by repeating the last frame (seed)."""
    if frames < 2:
        raise InputError(f"field 'frames': expected at least 2, got {frames}")
    t = motion.num_frames
    index = np.minimum(np.arange(frames), t - 1)
    return motion.replace(root_translation=motion.root_translation[index],
                          rotations=motion.rotations[index])


@dataclasses.dataclass(frozen=True)
class Clip:
    """A fixed-length window of a motion; frames at and after ``valid_frames`` are padding."""

    motion: Motion
    valid_frames: int
    start: int


def split_clips(motion: Motion, frames: int = CLIP_FRAMES, stride: int | None = None) -> list[Clip]:
    """Consecutive windows of ``frames`` frames starting every ``stride`` (default: no overlap).

    The last window (or the only one, for a short motion) is padded by repeating its last
    frame; a trailing window of a single frame is dropped.
    """
    stride = frames if stride is None else stride
    if stride < 1:
        raise InputError(f"field 'stride': expected at least 1, got {stride}")
    clips = []
    t = motion.num_frames
    for start in range(0, t, stride):
        stop = min(start + frames, t)
        if stop - start < 2:
            break
        part = motion.replace(root_translation=motion.root_translation[start:stop],
                              rotations=motion.rotations[start:stop])
        clips.append(Clip(pad_to_length(part, frames), stop - start, start))
        if stop == t:
            break
    return clips


# ---- bodies ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class SkeletonBody:
    """A rigid point set on a joint skeleton: a body stand-in where only geometry matters.

    ``rest_joints`` (22, 3) T-pose joints; ``rest_vertices`` (V, 3) points in the rest pose,
    each moving rigidly with joint ``vertex_segment[v]``. ``pose`` mirrors ``Body.pose``
    (pelvis at ``root_translation``) with numpy arrays.
    """

    rest_joints: np.ndarray
    rest_vertices: np.ndarray
    vertex_segment: np.ndarray

    def pose(self, root_translation, rotations) -> "SkeletonPosed":
        rotations = np.asarray(rotations, dtype=np.float64)
        joints = forward_kinematics(self.rest_joints, root_translation, rotations)
        g = global_rotations(rotations)
        seg = np.asarray(self.vertex_segment)
        local = self.rest_vertices - self.rest_joints[seg]
        verts = np.einsum("...vij,vj->...vi", g[..., seg, :, :], local) + joints[..., seg, :]
        return SkeletonPosed(vertices=verts, joints=joints, global_rotations=g)


@dataclasses.dataclass(frozen=True)
class SkeletonPosed:
    vertices: np.ndarray
    joints: np.ndarray
    global_rotations: np.ndarray


def skeleton_body(rest_joints: np.ndarray, points: dict[int, np.ndarray] | None = None) -> SkeletonBody:
    """A SkeletonBody whose vertices are the joints themselves plus extra ``points``
    (rest-pose positions, (n, 3) per joint index) attached to given joints."""
    rest_joints = np.asarray(rest_joints, dtype=np.float64)
    verts = [rest_joints]
    seg = [np.arange(NUM_JOINTS)]
    for joint, pts in (points or {}).items():
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
        verts.append(pts)
        seg.append(np.full(len(pts), joint))
    return SkeletonBody(rest_joints, np.concatenate(verts), np.concatenate(seg))


def _to_numpy(x) -> np.ndarray:
    if isinstance(x, np.ndarray):
        return x
    return x.detach().cpu().numpy()


def frame_heights(motion: Motion, body: Body | SkeletonBody, chunk: int = POSE_CHUNK) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: height of the lowest vertex and of the lowest foot vertex, both (T,) [m].

    Foot vertices are those whose segment is in ``skeleton.FOOT_SEGMENTS`` (ankles, feet).
    """
    seg = _to_numpy(body.vertex_segment)
    foot = np.isin(seg, FOOT_SEGMENTS)
    if not foot.any():
        raise InputError("body has no vertices on the foot segments (ankles, feet)")
    lowest, lowest_foot = [], []
    for start in range(0, motion.num_frames, chunk):
        root = motion.root_translation[start:start + chunk]
        rot = motion.rotations[start:start + chunk]
        z = _to_numpy(_pose(body, root, rot).vertices)[..., 2]
        lowest.append(z.min(axis=-1))
        lowest_foot.append(z[:, foot].min(axis=-1))
    return np.concatenate(lowest), np.concatenate(lowest_foot)


def _pose(body: Body | SkeletonBody, root: np.ndarray, rot: np.ndarray):
    if isinstance(body, SkeletonBody):
        return body.pose(root, rot)

    ref = body.rest_joints
    dtype, device = (ref.dtype, ref.device) if isinstance(ref, torch.Tensor) else (torch.float64, "cpu")
    with torch.no_grad():
        return body.pose(torch.tensor(root, dtype=dtype, device=device),
                         torch.tensor(rot, dtype=dtype, device=device))


def ground(motion: Motion, body: Body | SkeletonBody) -> Motion:
    """Shift the motion vertically so the body's lowest vertex over the sequence is at z = 0."""
    lowest, _ = frame_heights(motion, body)
    return translate(motion, (0.0, 0.0, -float(lowest.min())))


@dataclasses.dataclass(frozen=True)
class SupportCheck:
    """Outcome of HUMOS's ground-support filter for one motion on one body."""

    ok: bool
    reason: str
    lowest_vertex_m: float
    """Lowest vertex over the whole sequence [m]."""
    max_foot_height_m: float
    """Highest per-frame lowest-foot-vertex height [m]."""


def check_support(motion: Motion, body: Body | SkeletonBody, max_foot_height: float = MAX_FOOT_HEIGHT,
                  grounded_tol: float = GROUNDED_TOL) -> SupportCheck:
    """HUMOS's filter (§4.1): reject a motion whose feet are more than ``max_foot_height``
    above the ground in some frame, or whose lowest vertex over all frames is not grounded
    (further than ``grounded_tol`` from z = 0)."""
    lowest, lowest_foot = frame_heights(motion, body)
    low = float(lowest.min())
    high_foot = float(lowest_foot.max())
    if abs(low) > grounded_tol:
        reason = f"lowest vertex over the sequence at {low:+.3f} m: not grounded (tolerance {grounded_tol} m)"
        return SupportCheck(False, reason, low, high_foot)
    if high_foot > max_foot_height:
        frame = int(np.argmax(lowest_foot))
        reason = (f"feet {high_foot:.3f} m above ground at frame {frame} "
                  f"(limit {max_foot_height} m)")
        return SupportCheck(False, reason, low, high_foot)
    return SupportCheck(True, "", low, high_foot)


def filter_supported(motions: list[Motion], body: Body | SkeletonBody, **limits) -> list[Motion]:
    """The motions that pass ``check_support``; each dropped one is logged with its reason."""
    kept = []
    for motion in motions:
        check = check_support(motion, body, **limits)
        if check.ok:
            kept.append(motion)
        else:
            log.info("dropped motion %r: %s", motion.name, check.reason)
    return kept
