"""The Motion type, its ``.npz`` format, and forward kinematics over SMPL-22.

A ``Motion`` is identity-independent: ``root_translation`` is the world position of the
pelvis joint and ``rotations`` are local (parent-relative) SMPL-22 joint rotations whose
identity is the SMPL rest T-pose (Z up, facing -Y, left side +X; docs/CONTRACTS.md).
``source_identity`` records whose body the motion was captured on, when known.

File format (``docs/motion.md``): a ``np.savez_compressed`` archive (lossless) with keys
``format`` (= ``FORMAT``), ``version`` (= ``VERSION``), ``root_translation`` (T, 3) float64,
``rotations`` (T, 22, 3, 3) float64, ``fps`` () float64, ``name`` () str, ``joint_names``
(22,) str and ``source_identity`` () str (``Identity.to_dict()`` as JSON, "" when unknown).
Loading needs no pickle; the round trip is bit-exact.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np

from humos_sim.body.identity import Identity
from humos_sim.data.rotations import ROTATION_TOL, array_module, rotation_errors
from humos_sim.errors import InputError
from humos_sim.io import atomic_write
from humos_sim.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS

FORMAT = "humos-sim-motion"
VERSION = 1
MIN_FRAMES = 2  # our choice: a motion needs at least two frames (a velocity)


@dataclasses.dataclass(frozen=True, eq=False)
class Motion:
    """Root translation (T, 3) [m], local SMPL-22 rotations (T, 22, 3, 3), frame rate [Hz].

    Arrays are stored as read-only float64 copies; construction validates every field
    and raises ``InputError`` naming the bad one. Use ``replace`` for modified copies.
    """

    root_translation: np.ndarray
    rotations: np.ndarray
    fps: float
    name: str = ""
    source_identity: Identity | None = None

    def __post_init__(self) -> None:
        root = _as_float_array("root_translation", self.root_translation)
        rot = _as_float_array("rotations", self.rotations)
        if root.ndim != 2 or root.shape[1] != 3:
            raise InputError(f"field 'root_translation': expected shape (T, 3), got {root.shape}")
        if rot.shape[1:] != (NUM_JOINTS, 3, 3) or rot.ndim != 4:
            raise InputError(
                f"field 'rotations': expected shape (T, {NUM_JOINTS}, 3, 3), got {rot.shape}"
            )
        if root.shape[0] != rot.shape[0]:
            raise InputError(
                f"fields 'root_translation' and 'rotations' disagree on the number of frames: "
                f"{root.shape[0]} vs {rot.shape[0]}"
            )
        if root.shape[0] < MIN_FRAMES:
            raise InputError(
                f"field 'root_translation': expected at least {MIN_FRAMES} frames, got {root.shape[0]}"
            )
        _check_finite("root_translation", root)
        _check_finite("rotations", rot)
        _check_rotations(rot)
        fps = self.fps
        if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)):
            raise InputError(f"field 'fps': expected a number > 0, got {fps!r}")
        if not math.isfinite(float(fps)) or float(fps) <= 0.0:
            raise InputError(f"field 'fps': expected a finite number > 0, got {fps!r}")
        if not isinstance(self.name, str):
            raise InputError(f"field 'name': expected a string, got {type(self.name).__name__}")
        identity = self.source_identity
        if isinstance(identity, dict):
            identity = Identity.from_dict(identity)
        elif identity is not None and not isinstance(identity, Identity):
            raise InputError(
                f"field 'source_identity': expected an Identity or None, got {type(identity).__name__}"
            )
        root.flags.writeable = False
        rot.flags.writeable = False
        object.__setattr__(self, "root_translation", root)
        object.__setattr__(self, "rotations", rot)
        object.__setattr__(self, "fps", float(fps))
        object.__setattr__(self, "source_identity", identity)

    # ---- views ------------------------------------------------------------------------------
    @property
    def num_frames(self) -> int:
        return int(self.root_translation.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame: (T - 1) / fps."""
        return (self.num_frames - 1) / self.fps

    @property
    def times(self) -> np.ndarray:
        """Frame times [s], starting at 0."""
        return np.arange(self.num_frames) / self.fps

    def replace(self, **changes) -> "Motion":
        """A validated copy with some fields replaced."""
        return dataclasses.replace(self, **changes)

    def global_rotations(self) -> np.ndarray:
        """World orientation of every joint, (T, 22, 3, 3)."""
        return global_rotations(self.rotations)

    def joint_positions(self, rest_joints: np.ndarray) -> np.ndarray:
        """World joint positions (T, 22, 3) on a skeleton with these rest (T-pose) joints."""
        return forward_kinematics(rest_joints, self.root_translation, self.rotations)

    # ---- files --------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the documented ``.npz`` format atomically (temporary file + rename)."""
        path = Path(path)
        identity = "" if self.source_identity is None else json.dumps(self.source_identity.to_dict())
        arrays = dict(
            format=np.array(FORMAT),
            version=np.array(VERSION),
            root_translation=self.root_translation,
            rotations=self.rotations,
            fps=np.array(self.fps, dtype=np.float64),
            name=np.array(self.name),
            joint_names=np.array(JOINT_NAMES),
            source_identity=np.array(identity),
        )
        write_atomic(path, lambda f: np.savez_compressed(f, **arrays))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Motion":
        """Read a file written by ``save``; a malformed file raises ``InputError``."""
        return from_npz_arrays(read_npz(path), str(path))


def from_npz_arrays(data: dict, where: str) -> Motion:
    """Build a Motion from the arrays of one of our ``.npz`` files (``where`` names it)."""
    keys = set(data)
    required = {"format", "version", "root_translation", "rotations", "fps", "joint_names"}
    missing = sorted(required - keys)
    if missing:
        raise InputError(f"{where}: missing field(s) {missing} of a {FORMAT} file")
    if str(data["format"]) != FORMAT:
        raise InputError(f"{where}: field 'format': expected {FORMAT!r}, got {str(data['format'])!r}")
    if int(data["version"]) != VERSION:
        raise InputError(f"{where}: field 'version': expected {VERSION}, got {int(data['version'])}")
    names = tuple(str(n) for n in data["joint_names"])
    if names != JOINT_NAMES:
        raise InputError(f"{where}: field 'joint_names': expected the SMPL-22 names {list(JOINT_NAMES)}")
    identity_text = str(data["source_identity"]) if "source_identity" in keys else ""
    try:
        identity = Identity.from_dict(json.loads(identity_text)) if identity_text else None
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: field 'source_identity': not valid JSON ({exc})") from None
    fps = data["fps"]
    if fps.shape != ():
        raise InputError(f"{where}: field 'fps': expected a scalar, got shape {fps.shape}")
    try:
        return Motion(
            root_translation=data["root_translation"],
            rotations=data["rotations"],
            fps=float(fps),
            name=str(data["name"]) if "name" in keys else "",
            source_identity=identity,
        )
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def read_npz(path) -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` archive (no pickle); unreadable files raise ``InputError``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"motion file {str(path)!r} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"motion file {str(path)!r} is not a readable .npz archive: {exc}") from None
    except AttributeError:
        raise InputError(f"motion file {str(path)!r} is a single .npy array, not an .npz archive") from None


def write_atomic(path: Path, write) -> None:
    """Call ``write(file)`` on a temporary file beside ``path``, then rename it into place."""
    atomic_write(path, write)


# ---- validation helpers --------------------------------------------------------------------
def _as_float_array(field: str, value) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"field {field!r}: expected an array of numbers") from None
    return arr


def _check_finite(field: str, arr: np.ndarray) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        frame = int(np.argwhere(bad)[0][0])
        raise InputError(f"field {field!r}: non-finite value at frame {frame}")


def _check_rotations(rot: np.ndarray) -> None:
    ortho, det = rotation_errors(rot)
    bad = (ortho > ROTATION_TOL) | (det > ROTATION_TOL)
    if bad.any():
        frame, joint = (int(i) for i in np.argwhere(bad)[0])
        raise InputError(
            f"field 'rotations': frame {frame} joint {joint} ({JOINT_NAMES[joint]}) is not a "
            f"rotation (max |R^T R - I| = {ortho[frame, joint]:.2e}, |det - 1| = "
            f"{det[frame, joint]:.2e}, tolerance {ROTATION_TOL})"
        )


# ---- kinematics ----------------------------------------------------------------------------
def global_rotations(rotations):
    """Local SMPL-22 rotations [..., 22, 3, 3] to world orientations (the root's is already
    global). numpy or torch."""
    out = [rotations[..., 0, :, :]]
    for j in range(1, NUM_JOINTS):
        out.append(out[PARENTS[j]] @ rotations[..., j, :, :])
    return array_module(rotations).stack(out, -3)


def local_rotations(global_rots):
    """Inverse of ``global_rotations``; numpy or torch."""
    out = [global_rots[..., 0, :, :]]
    for j in range(1, NUM_JOINTS):
        out.append(global_rots[..., PARENTS[j], :, :].swapaxes(-1, -2) @ global_rots[..., j, :, :])
    return array_module(global_rots).stack(out, -3)


def forward_kinematics(rest_joints, root_translation, rotations) -> np.ndarray:
    """World joint positions [..., T, 22, 3] of a skeleton with rest joints (22, 3).

    The pelvis goes to ``root_translation``; every other joint is its parent's position
    plus the parent's world rotation applied to the rest offset (SMPL's convention, as
    ``Body.pose`` in docs/CONTRACTS.md).
    """
    rest = np.asarray(rest_joints, dtype=np.float64)
    g = global_rotations(np.asarray(rotations, dtype=np.float64))
    pos = [np.asarray(root_translation, dtype=np.float64)]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        pos.append(pos[p] + g[..., p, :, :] @ (rest[j] - rest[p]))
    return np.stack(pos, axis=-2)


def horizontal_root_speed(motion: Motion) -> np.ndarray:
    """Horizontal (x, y) root speed between consecutive frames [m/s], shape (T - 1,)."""
    step = np.diff(motion.root_translation[:, :2], axis=0)
    return np.linalg.norm(step, axis=-1) * motion.fps


def mean_root_speed(motion: Motion) -> float:
    """Mean horizontal root speed [m/s] (sanity figures of docs/design.md: walk ~0.98, run ~3.56)."""
    return float(horizontal_root_speed(motion).mean())
