"""BVH (Biovision hierarchy) motion files as SMPL-22 Motions, and Motions as BVH files.

Reading (``load_bvh``): the file's skeleton is parsed, posed with its channels, and its joints
are matched to the 22 SMPL joints by name (``JOINT_MAPS``: CMU's BVH release, Mixamo,
Biovision-style files and our own export; or a map of your own). Per frame, each matched
joint's world orientation is carried over and the SMPL local rotations follow from them, so
joints the file has in excess (CMU's ``LHipJoint``, fingers) or lacks (a second spine joint)
need no special case: a SMPL joint without a match turns with its parent.

* Axes: the up axis is the file's signed axis closest to ankles -> head in the rest pose, the
  left axis the one closest to right hip -> left hip; they map to our +Z and +X (facing -Y).
* Units: metres, centimetres or millimetres, told apart by the rest height of the head above
  the ankles (``UNIT_RANGES``); anything else (inches, CMU's ASF units) needs ``scale``.
* Rest pose: identity rotations in our convention are SMPL's T-pose. A file whose rest pose is
  not a T-pose (arms hanging, an A-pose) has its limbs aligned: a limb bone whose rest
  direction is more than ``ALIGN_MIN_ANGLE`` (15 degrees) from the T-pose's
  (``skeleton.TPOSE_JOINTS``) gets the shortest rotation taking the T-pose bone onto the
  file's rest bone (``rest="auto"``); a wrist is aligned with its elbow.
  Only legs (hips, knees) and arms (shoulders, elbows, wrists) are aligned. The trunk (pelvis,
  spine, neck, head), collars and feet are not: their rest bones differ from rig to rig with
  where the joints sit (chest joint; ankle height over the ball of the foot, e.g. Mixamo's foot
  bone points 40 degrees down, anny's 16), while every rig's rest has them upright and flat.
* Root: the matched pelvis joint's position is the root translation (positions of other
  joints' channels move the file's skeleton only). The clip has no body: ground it for one
  (``humos_sim.data.preprocess.ground``) or give it a fitted source identity
  (``fit_identity=True``, ``humos_sim.body.fit``).

Writing (``write_bvh``): the 22 SMPL joints under their own names, offsets of a body's rest
joints, Y up and facing +Z (the common BVH convention, e.g. Blender's importer defaults), in
centimetres, ZXY Euler channels in degrees; reading that file back gives the Motion again.
"""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from humos_sim.body.fit import fit_anny_identity
from humos_sim.data.motion import Motion, local_rotations
from humos_sim.data.rotations import shortest_rotation, snap_to_axis
from humos_sim.errors import InputError
from humos_sim.io import atomic_write_bytes
from humos_sim.skeleton import HEAD_ABOVE_ANKLES_M, JOINT_INDEX, JOINT_NAMES, NUM_JOINTS, PARENTS, TPOSE_JOINTS

ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")

# SMPL joint -> joint name in each convention (None: the convention has no such joint).
# CMU: the BVH release of the CMU Graphics Lab Motion Capture Database (cgspeed.com); Mixamo:
# Adobe Mixamo rigs (names after any "mixamorig:" prefix); biovision: the classic Biovision
# names (Chest/Chest2, LeftCollar, LeftShoulder = upper arm); smpl: SMPL's joint names as SMPL ->
# BVH converters write them (Pelvis, L_Hip, ..., R_Wrist); unreal: the Unreal Engine mannequin
# (thigh_l, calf_l, ..., spine_01-03, clavicle_l); humos-sim: ``write_bvh``.
_LIMBS_CMU = {
    "pelvis": "Hips", "l_hip": "LeftUpLeg", "r_hip": "RightUpLeg", "l_knee": "LeftLeg",
    "r_knee": "RightLeg", "l_ankle": "LeftFoot", "r_ankle": "RightFoot", "l_foot": "LeftToeBase",
    "r_foot": "RightToeBase", "neck": "Neck", "head": "Head", "l_collar": "LeftShoulder",
    "r_collar": "RightShoulder", "l_shoulder": "LeftArm", "r_shoulder": "RightArm",
    "l_elbow": "LeftForeArm", "r_elbow": "RightForeArm", "l_wrist": "LeftHand", "r_wrist": "RightHand",
}
_SMPL_NAMES = ("Pelvis", "L_Hip", "R_Hip", "Spine1", "L_Knee", "R_Knee", "Spine2", "L_Ankle", "R_Ankle",
               "Spine3", "L_Foot", "R_Foot", "Neck", "L_Collar", "R_Collar", "Head", "L_Shoulder",
               "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist")
_UNREAL_TRUNK = {"pelvis": "pelvis", "spine1": "spine_01", "spine2": "spine_02", "spine3": "spine_03",
                 "neck": "neck_01", "head": "head"}
_UNREAL_SIDE = {"hip": "thigh", "knee": "calf", "ankle": "foot", "foot": "ball", "collar": "clavicle",
                "shoulder": "upperarm", "elbow": "lowerarm", "wrist": "hand"}
JOINT_MAPS: dict[str, dict[str, str | None]] = {
    "humos-sim": {name: name for name in JOINT_NAMES},
    "smpl": dict(zip(JOINT_NAMES, _SMPL_NAMES)),
    "unreal": {**_UNREAL_TRUNK,
               **{f"{s}_{ours}": f"{theirs}_{s}" for ours, theirs in _UNREAL_SIDE.items() for s in "lr"}},
    "cmu": {**_LIMBS_CMU, "spine1": "LowerBack", "spine2": "Spine", "spine3": "Spine1"},
    "mixamo": {**_LIMBS_CMU, "spine1": "Spine", "spine2": "Spine1", "spine3": "Spine2"},
    "biovision": {
        "pelvis": "Hips", "l_hip": "LeftHip", "r_hip": "RightHip", "l_knee": "LeftKnee",
        "r_knee": "RightKnee", "l_ankle": "LeftAnkle", "r_ankle": "RightAnkle", "l_foot": None,
        "r_foot": None, "spine1": "Chest", "spine2": None, "spine3": "Chest2", "neck": "Neck",
        "head": "Head", "l_collar": "LeftCollar", "r_collar": "RightCollar",
        "l_shoulder": "LeftShoulder", "r_shoulder": "RightShoulder", "l_elbow": "LeftElbow",
        "r_elbow": "RightElbow", "l_wrist": "LeftWrist", "r_wrist": "RightWrist",
    },
}
# Joints a map must match (the rest may be None): they carry the legs, arms and axes.
REQUIRED_JOINTS = ("pelvis", "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle", "neck",
                   "l_shoulder", "r_shoulder", "l_elbow", "r_elbow")

# The joints ``rest="auto"|"align"`` may align, each with the child that defines its bone
# (None: a leaf, which continues its parent's bone, and is aligned only with its parent: a hand's
# direction from its fingers is too rough to judge alone); the T-pose is ``skeleton.TPOSE_JOINTS``.
ALIGNED_BONES: dict[str, str | None] = {
    "l_hip": "l_knee", "r_hip": "r_knee", "l_knee": "l_ankle", "r_knee": "r_ankle", "l_shoulder": "l_elbow",
    "r_shoulder": "r_elbow", "l_elbow": "l_wrist", "r_elbow": "r_wrist", "l_wrist": None, "r_wrist": None,
}
# Ours: a T-pose bone within 15 degrees of the file's rest bone is the same bone. T-poses differ
# by less (measured against TPOSE_JOINTS: anny presets' legs <= 1.2 degrees, DeepMimic's 4.8, a
# Mixamo rig's 7.3); rests that are not T-poses by more (an A-pose arm 45, hanging arms 84-90).
ALIGN_MIN_ANGLE = np.deg2rad(15.0)
REST_MODES = ("auto", "tpose", "align")
# Rest height of the head joint above the ankles (file units) read as metres, cm and mm.
UNIT_RANGES = tuple((scale, HEAD_ABOVE_ANKLES_M[0] / scale, HEAD_ABOVE_ANKLES_M[1] / scale)
                    for scale in (1.0, 0.01, 0.001))
EXPORT_SCALE = 100.0  # file units per metre in ``write_bvh`` (centimetres)
EXPORT_DECIMALS = 6  # ours: 1e-6 degrees and 1e-6 cm, far below any mocap noise
# Our axes -> the export's (Y up, facing +Z, left +X), as a matrix acting on our vectors.
EXPORT_BASIS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclasses.dataclass(frozen=True)
class BvhSkeleton:
    """The HIERARCHY of a BVH file: joints in file order (parents before children)."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray  # (J, 3) file units, file axes
    channels: tuple[tuple[str, ...], ...]
    end_sites: dict[int, np.ndarray]  # joint -> End Site offset

    def rest_positions(self) -> np.ndarray:
        """(J, 3) joint positions with every channel at zero (file units and axes)."""
        pos = np.zeros((len(self.names), 3))
        for j, p in enumerate(self.parents):
            pos[j] = self.offsets[j] + (pos[p] if p >= 0 else 0.0)
        return pos

    def child_offsets(self, j: int) -> np.ndarray:
        """(K, 3) offsets of joint ``j``'s children and End Site."""
        kids = [self.offsets[k] for k, p in enumerate(self.parents) if p == j]
        if j in self.end_sites:
            kids.append(self.end_sites[j])
        return np.array(kids).reshape(-1, 3)


@dataclasses.dataclass(frozen=True)
class BvhClip:
    skeleton: BvhSkeleton
    frames: np.ndarray  # (T, channels)
    frame_time: float  # s


# ---- parsing ---------------------------------------------------------------------------------
class _Tokens:
    """Whitespace tokens with their line numbers, for errors that say where."""

    def __init__(self, text: str, source: str):
        self.source = source
        self.items = [(tok, n) for n, line in enumerate(text.splitlines(), 1) for tok in line.split()]
        self.pos = 0

    def next(self, expected: str = "") -> str:
        if self.pos >= len(self.items):
            raise InputError(f"BVH {self.source}: unexpected end of file"
                             + (f", expected {expected}" if expected else ""))
        tok = self.items[self.pos][0]
        self.pos += 1
        if expected and tok != expected:
            raise self.error(f"expected {expected!r}, got {tok!r}")
        return tok

    def number(self, what: str) -> float:
        tok = self.next()
        try:
            return float(tok)
        except ValueError:
            raise self.error(f"{what}: expected a number, got {tok!r}") from None

    def error(self, message: str) -> InputError:
        line = self.items[min(self.pos, len(self.items)) - 1][1] if self.items else 0
        return InputError(f"BVH {self.source}, line {line}: {message}")


def parse_bvh(text: str, source: str = "<text>") -> BvhClip:
    """A BVH file's text -> ``BvhClip``; malformed input raises ``InputError`` with the line."""
    tok = _Tokens(text, source)
    tok.next("HIERARCHY")
    tok.next("ROOT")
    names, parents, offsets, channels, end_sites = [], [], [], [], {}

    def joint(parent: int) -> None:
        names.append(tok.next())
        index = len(names) - 1
        parents.append(parent)
        tok.next("{")
        tok.next("OFFSET")
        offsets.append([tok.number("OFFSET") for _ in range(3)])
        tok.next("CHANNELS")
        count = tok.number("CHANNELS")
        if count != int(count) or count < 0:
            raise tok.error(f"CHANNELS: expected a channel count, got {count}")
        chans = tuple(tok.next() for _ in range(int(count)))
        bad = [c for c in chans if c not in ROTATION_CHANNELS + POSITION_CHANNELS]
        if bad:
            raise tok.error(f"joint {names[index]!r}: unknown channel {bad[0]!r}, expected "
                            f"{', '.join(POSITION_CHANNELS + ROTATION_CHANNELS)}")
        channels.append(chans)
        while True:
            word = tok.next()
            if word == "}":
                return
            if word == "JOINT":
                joint(index)
            elif word == "End":
                tok.next("Site")
                tok.next("{")
                tok.next("OFFSET")
                end_sites[index] = np.array([tok.number("OFFSET") for _ in range(3)])
                tok.next("}")
            else:
                raise tok.error(f"expected JOINT, End Site or '}}', got {word!r}")

    joint(-1)
    tok.next("MOTION")
    tok.next("Frames:")
    count = tok.number("Frames")
    if count != int(count) or count < 2:
        raise tok.error(f"Frames: expected a whole number >= 2, got {count}")
    tok.next("Frame")
    tok.next("Time:")
    frame_time = tok.number("Frame Time")
    if not frame_time > 0:
        raise tok.error(f"Frame Time: expected seconds > 0, got {frame_time}")
    width = sum(len(c) for c in channels)
    values = [t for t, _ in tok.items[tok.pos:]]
    if len(values) != int(count) * width:
        raise InputError(f"BVH {source}: MOTION: expected {int(count)} frames of {width} channel values "
                         f"({int(count) * width} numbers), got {len(values)} numbers")
    try:
        frames = np.array(values, dtype=np.float64).reshape(int(count), width)
    except ValueError:
        raise InputError(f"BVH {source}: MOTION: channel values must be numbers") from None
    if not np.all(np.isfinite(frames)):
        raise InputError(f"BVH {source}: MOTION: non-finite value at frame "
                         f"{int(np.argwhere(~np.isfinite(frames))[0][0])}")
    skeleton = BvhSkeleton(tuple(names), tuple(parents), np.array(offsets, dtype=np.float64),
                           tuple(channels), end_sites)
    return BvhClip(skeleton, frames, frame_time)


def read_bvh(path: str | Path) -> BvhClip:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"BVH file {str(path)!r} does not exist")
    return parse_bvh(path.read_text(errors="replace"), str(path))


def pose(clip: BvhClip) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (T, J, 3, 3) and positions (T, J, 3) of every joint (file units, axes).

    A joint's channels apply in the order listed (``Zrotation Xrotation Yrotation`` is
    R = Rz Rx Ry, degrees); position channels replace that axis of its offset.
    """
    sk = clip.skeleton
    t = clip.frames.shape[0]
    rot = np.empty((t, len(sk.names), 3, 3))
    pos = np.empty((t, len(sk.names), 3))
    col = 0
    for j, chans in enumerate(sk.channels):
        values = clip.frames[:, col:col + len(chans)]
        col += len(chans)
        local_pos = np.tile(sk.offsets[j], (t, 1))
        axes = ""
        angles = []
        for c, name in enumerate(chans):
            if name in POSITION_CHANNELS:
                local_pos[:, POSITION_CHANNELS.index(name)] = values[:, c]
            else:
                axes += name[0]
                angles.append(values[:, c])
        local = (Rotation.from_euler(axes, np.stack(angles, -1), degrees=True).as_matrix()
                 if axes else np.tile(np.eye(3), (t, 1, 1)))
        p = sk.parents[j]
        if p < 0:
            rot[:, j], pos[:, j] = local, local_pos
        else:
            rot[:, j] = rot[:, p] @ local
            pos[:, j] = pos[:, p] + np.einsum("tij,tj->ti", rot[:, p], local_pos)
    return rot, pos


# ---- matching ----------------------------------------------------------------------------------
def _bare(name: str) -> str:
    """A joint name without a namespace prefix (``mixamorig:Hips`` -> ``Hips``)."""
    return name.rsplit(":", 1)[-1]


def naming(skeleton: BvhSkeleton) -> str | None:
    """The first preset of ``JOINT_MAPS`` all of whose names the file has, or None."""
    names = {_bare(n) for n in skeleton.names}
    return next((k for k, m in JOINT_MAPS.items() if all(v is None or v in names for v in m.values())), None)


def resolve_map(skeleton: BvhSkeleton, joint_map: str | dict | None = None) -> dict[str, int]:
    """SMPL joint -> index of the file joint, from a preset name, a dict
    ``{smpl_joint: file_joint_name | None}`` or (None) the first preset all of whose names
    the file has."""
    index = {_bare(n): j for j, n in enumerate(skeleton.names)}
    if joint_map is None:
        preset = naming(skeleton)
        if preset is not None:
            joint_map = JOINT_MAPS[preset]
        else:
            raise InputError(
                f"BVH joints {sorted(index)}: no known naming ({', '.join(JOINT_MAPS)}) matches; "
                "pass joint_map, a JSON object {smpl_joint: file_joint_name} "
                f"(SMPL joints: {', '.join(JOINT_NAMES)})")
    elif isinstance(joint_map, str):
        if joint_map not in JOINT_MAPS:
            raise InputError(f"joint_map: expected one of {', '.join(JOINT_MAPS)} or a JSON object, got {joint_map!r}")
        joint_map = JOINT_MAPS[joint_map]
    if not isinstance(joint_map, dict):
        raise InputError(f"joint_map: expected a preset name or a dict, got {type(joint_map).__name__}")
    unknown = sorted(set(joint_map) - set(JOINT_NAMES))
    if unknown:
        raise InputError(f"joint_map: unknown SMPL joint {unknown[0]!r}; expected keys among {', '.join(JOINT_NAMES)}")
    missing = [j for j in REQUIRED_JOINTS if joint_map.get(j) is None]
    if missing:
        raise InputError(f"joint_map: SMPL joint {missing[0]!r} needs a file joint "
                         f"(required: {', '.join(REQUIRED_JOINTS)})")
    out = {}
    for smpl, name in joint_map.items():
        if name is None:
            continue
        if _bare(str(name)) not in index:
            raise InputError(f"joint_map[{smpl!r}]: the file has no joint {name!r}; it has {sorted(index)}")
        out[smpl] = index[_bare(str(name))]
    return out


def _head_over_ankles(rest: np.ndarray, match: dict[str, int]) -> np.ndarray:
    """Rest vector from the ankles' midpoint to the head (the neck if the file has no head)."""
    ankles = (rest[match["l_ankle"]] + rest[match["r_ankle"]]) / 2.0
    return rest[match.get("head", match["neck"])] - ankles


def basis(rest: np.ndarray, match: dict[str, int]) -> np.ndarray:
    """The matrix C taking file vectors to ours (file up -> +Z, file left -> +X)."""
    up = snap_to_axis(_head_over_ankles(rest, match), "BVH rest pose: up")
    left = snap_to_axis(rest[match["l_hip"]] - rest[match["r_hip"]], "BVH rest pose: left",
                        exclude=int(np.abs(up).argmax()))
    forward = np.cross(left, up)  # ours: left x up = facing (-Y)
    file_axes = np.stack([left, -forward, up], 1)  # columns: file vectors of our +X, +Y, +Z
    return file_axes.T


def unit_scale(rest: np.ndarray, match: dict[str, int], up: np.ndarray) -> float:
    """Metres per file unit from the rest height of the head above the ankles (``UNIT_RANGES``)."""
    height = float(_head_over_ankles(rest, match) @ up)
    for scale, low, high in UNIT_RANGES:
        if low <= height <= high:
            return scale
    raise InputError(f"BVH units: the head is {height:.4g} units above the ankles at rest, which reads as "
                     "neither metres, centimetres nor millimetres; pass scale (metres per unit: 0.0254 "
                     "for inches, 0.056444 for CMU's ASF units)")


def rest_alignment(skeleton: BvhSkeleton, match: dict[str, int], C: np.ndarray, rest: str = "auto"
                   ) -> dict[str, np.ndarray]:
    """SMPL joint -> A, the rotation taking its T-pose bone onto the file's rest bone (our axes),
    for the limb joints that are aligned (module docstring); other joints: identity."""
    if rest not in REST_MODES:
        raise InputError(f"rest: expected one of {', '.join(REST_MODES)}, got {rest!r}")
    out: dict[str, np.ndarray] = {}
    if rest == "tpose":
        return out
    pos = skeleton.rest_positions()
    tpose = np.array(TPOSE_JOINTS)
    for name, child in ALIGNED_BONES.items():
        if name not in match:
            continue
        j = match[name]
        k = JOINT_INDEX[name]
        ref = tpose[JOINT_INDEX[child]] - tpose[k] if child else tpose[k] - tpose[PARENTS[k]]
        if child in match:
            d = pos[match[child]] - pos[j]
        else:  # a leaf, or a child the file lacks: towards its own children
            kids = skeleton.child_offsets(j)
            d = kids.mean(0) if len(kids) else np.zeros(3)
        d = C @ d
        if np.linalg.norm(d) < 1e-9:
            continue
        d, ref = d / np.linalg.norm(d), np.asarray(ref) / np.linalg.norm(ref)
        if child is None:
            aligned = JOINT_NAMES[PARENTS[k]] in out
        else:
            aligned = rest == "align" or np.arccos(np.clip(d @ ref, -1.0, 1.0)) > ALIGN_MIN_ANGLE
        if aligned:
            out[name] = shortest_rotation(ref, d)
    return out


# ---- conversion ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Retarget:
    match: dict[str, int]  # SMPL joint -> file joint
    C: np.ndarray  # file axes -> ours
    scale: float  # metres per file unit
    align: dict[str, np.ndarray]  # SMPL joint -> rest alignment (absent: identity)

    def matched(self, j: int) -> str:
        """SMPL joint ``j`` or, if the file lacks it, its nearest ancestor the file has."""
        while JOINT_NAMES[j] not in self.match:
            j = PARENTS[j]
        return JOINT_NAMES[j]

    def rest_world(self, j: int) -> np.ndarray:
        """World rotation of SMPL joint ``j`` in the file's rest pose (unmatched: its parent's)."""
        return self.align.get(self.matched(j), np.eye(3))


def _retarget(clip: BvhClip, joint_map, scale, rest: str) -> _Retarget:
    match = resolve_map(clip.skeleton, joint_map)
    rest_pos = clip.skeleton.rest_positions()
    C = basis(rest_pos, match)
    if scale is None:
        scale = unit_scale(rest_pos, match, C[2])
    elif isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0:
        raise InputError(f"scale: expected metres per file unit > 0, got {scale!r}")
    return _Retarget(match, C, float(scale), rest_alignment(clip.skeleton, match, C, rest))


def bvh_to_motion(clip: BvhClip, joint_map: str | dict | None = None, scale: float | None = None,
                  rest: str = "auto", name: str = "") -> Motion:
    """A ``BvhClip`` as a Motion (module docstring); ``scale`` in metres per file unit."""
    r = _retarget(clip, joint_map, scale, rest)
    rot, pos = pose(clip)
    world = np.empty((clip.frames.shape[0], NUM_JOINTS, 3, 3))
    for j, smpl in enumerate(JOINT_NAMES):
        if smpl in r.match:
            world[:, j] = r.C @ rot[:, r.match[smpl]] @ r.C.T @ r.align.get(smpl, np.eye(3))
        else:
            world[:, j] = world[:, PARENTS[j]]
    root = r.scale * pos[:, r.match["pelvis"]] @ r.C.T
    return Motion(root_translation=root, rotations=local_rotations(world), fps=1.0 / clip.frame_time, name=name)


def describe(clip: BvhClip, joint_map: str | dict | None = None, scale: float | None = None,
             rest: str = "auto") -> dict:
    """How ``bvh_to_motion`` reads this file, as JSON-ready figures: the naming matched, SMPL joint
    -> file joint, SMPL joints the file lacks, file joints it ignores, the file axes that become
    our +Z (up) and +X (left), metres per unit and the joints aligned out of a non-T-pose rest."""
    r = _retarget(clip, joint_map, scale, rest)
    sk = clip.skeleton

    def axis(v: np.ndarray) -> str:
        k = int(np.abs(v).argmax())
        return ("+" if v[k] > 0 else "-") + "xyz"[k]

    used = set(r.match.values())
    return {
        "naming": (joint_map if isinstance(joint_map, str) else "custom") if joint_map is not None
        else naming(sk),
        "joints": {smpl: sk.names[j] for smpl, j in r.match.items()},
        "missing": [n for n in JOINT_NAMES if n not in r.match],
        "ignored": [n for j, n in enumerate(sk.names) if j not in used],
        "up_axis": axis(r.C[2]), "left_axis": axis(r.C[0]),
        "metres_per_unit": r.scale,
        "aligned": [n for n in JOINT_NAMES if n in r.align],
    }


def smpl_rest_joints(clip: BvhClip, joint_map: str | dict | None = None, scale: float | None = None,
                     rest: str = "auto") -> np.ndarray:
    """The file's skeleton as SMPL-22 rest joints (22, 3), metres, our axes: its bones with the
    aligned limbs turned back into the T-pose, so that ``bvh_to_motion``'s Motion posed on them
    (``Motion.joint_positions``) puts every matched joint where the file does (where no unmatched
    file joint between two matched ones turns). The pelvis is where the file's rest pose puts
    it, unmatched joints sit at their parent's. E.g. for ``humos_sim.body.fit.fit_anny_identity``."""
    r = _retarget(clip, joint_map, scale, rest)
    file_rest = r.scale * clip.skeleton.rest_positions() @ r.C.T
    out = np.zeros((NUM_JOINTS, 3))
    out[0] = file_rest[r.match["pelvis"]]
    for j in range(1, NUM_JOINTS):
        if JOINT_NAMES[j] not in r.match:
            out[j] = out[PARENTS[j]]
            continue
        parent = r.matched(PARENTS[j])  # the unmatched joints in between sit where it does
        bone = file_rest[r.match[JOINT_NAMES[j]]] - file_rest[r.match[parent]]
        out[j] = out[JOINT_INDEX[parent]] + r.rest_world(PARENTS[j]).T @ bone
    return out


def load_bvh(path: str | Path, joint_map: str | dict | Path | None = None, scale: float | None = None,
             rest: str = "auto", fit_identity: bool = False) -> Motion:
    """A BVH file as a Motion. ``joint_map``: a preset (``JOINT_MAPS``), a dict or a JSON file
    of one; ``fit_identity``: give it the anny identity fitted to its skeleton as source."""
    clip = read_bvh(path)
    if isinstance(joint_map, Path) or (isinstance(joint_map, str) and joint_map.endswith(".json")):
        joint_map = _read_map(Path(joint_map))
    motion = bvh_to_motion(clip, joint_map, scale, rest, name=Path(path).stem)
    if fit_identity:
        identity, _ = fit_anny_identity(smpl_rest_joints(clip, joint_map, scale, rest), name=f"{Path(path).stem}-fit")
        motion = motion.replace(source_identity=identity)
    return motion


def _read_map(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"joint_map {str(path)!r}: expected a JSON object {{smpl_joint: file_joint_name}}: "
                         f"{exc}") from None
    if not isinstance(data, dict):
        raise InputError(f"joint_map {str(path)!r}: expected a JSON object {{smpl_joint: file_joint_name}}")
    return data


# ---- writing ------------------------------------------------------------------------------------
def clip_from_pose(skeleton: BvhSkeleton, world_rotations: np.ndarray, root_position: np.ndarray,
                   frame_time: float) -> BvhClip:
    """The ``BvhClip`` whose ``pose`` gives these world rotations (T, J, 3, 3) and root positions
    (T, 3) (file axes and units): local rotations as Euler angles in each joint's channel order;
    position channels of other joints keep their offsets."""
    t = world_rotations.shape[0]
    columns = []
    for j, chans in enumerate(skeleton.channels):
        p = skeleton.parents[j]
        local = world_rotations[:, j] if p < 0 else np.swapaxes(world_rotations[:, p], -1, -2) @ world_rotations[:, j]
        axes = "".join(c[0] for c in chans if c in ROTATION_CHANNELS)
        if axes and len(axes) != 3:
            raise InputError(f"joint {skeleton.names[j]!r}: writing needs 0 or 3 rotation channels, got {axes!r}")
        euler = Rotation.from_matrix(local).as_euler(axes, degrees=True) if axes else np.zeros((t, 0))
        origin = root_position if p < 0 else np.tile(skeleton.offsets[j], (t, 1))
        k = 0
        for c in chans:
            if c in POSITION_CHANNELS:
                columns.append(origin[:, POSITION_CHANNELS.index(c)])
            else:
                columns.append(euler[:, k])
                k += 1
    return BvhClip(skeleton, np.stack(columns, 1) if columns else np.zeros((t, 0)), frame_time)


def format_bvh(clip: BvhClip, decimals: int = EXPORT_DECIMALS) -> str:
    """The text of a ``BvhClip`` (joints written depth-first, frame columns in that order)."""
    sk, fmt = clip.skeleton, f"{{:.{decimals}f}}"
    children = {j: [c for c, p in enumerate(sk.parents) if p == j] for j in range(-1, len(sk.names))}
    starts = np.cumsum([0] + [len(c) for c in sk.channels])
    out, columns = io.StringIO(), []

    def write(j: int, depth: int) -> None:
        pad = "  " * depth
        out.write(f"{pad}{'JOINT' if depth else 'ROOT'} {sk.names[j]}\n{pad}{{\n")
        out.write(f"{pad}  OFFSET {' '.join(fmt.format(v) for v in sk.offsets[j])}\n")
        out.write(f"{pad}  {' '.join(['CHANNELS', str(len(sk.channels[j])), *sk.channels[j]])}\n")
        columns.extend(range(starts[j], starts[j + 1]))
        for c in children[j]:
            write(c, depth + 1)
        if j in sk.end_sites:
            out.write(f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET "
                      f"{' '.join(fmt.format(v) for v in sk.end_sites[j])}\n{pad}  }}\n")
        out.write(f"{pad}}}\n")

    out.write("HIERARCHY\n")
    if len(children[-1]) != 1:
        raise InputError(f"BVH skeleton: expected one root joint, got {len(children[-1])}")
    write(children[-1][0], 0)
    out.write(f"MOTION\nFrames: {clip.frames.shape[0]}\nFrame Time: {clip.frame_time:.9f}\n")
    for row in clip.frames[:, columns]:
        out.write(" ".join(fmt.format(v) for v in row) + "\n")
    return out.getvalue()


def motion_to_bvh(motion: Motion, rest_joints: np.ndarray) -> BvhClip:
    """``motion`` on a skeleton with these rest joints (22, 3) m, as a ``BvhClip`` in the export
    convention (module docstring). Leaves (head, toes, wrists) end in an End Site half as long
    as their incoming bone, which only viewers use."""
    rest = np.asarray(rest_joints, dtype=np.float64)
    if rest.shape != (NUM_JOINTS, 3):
        raise InputError(f"rest_joints: expected shape ({NUM_JOINTS}, 3), got {rest.shape}")
    E, k = EXPORT_BASIS, EXPORT_SCALE
    offsets = np.array([E @ (rest[j] - rest[p]) * k if p >= 0 else np.zeros(3) for j, p in enumerate(PARENTS)])
    leaves = set(range(NUM_JOINTS)) - set(PARENTS)
    rot = ("Zrotation", "Xrotation", "Yrotation")
    skeleton = BvhSkeleton(
        names=JOINT_NAMES, parents=PARENTS, offsets=offsets,
        channels=tuple(POSITION_CHANNELS + rot if j == 0 else rot for j in range(NUM_JOINTS)),
        end_sites={j: 0.5 * offsets[j] for j in sorted(leaves)})
    world = E @ motion.global_rotations() @ E.T
    return clip_from_pose(skeleton, world, motion.root_translation @ E.T * k, 1.0 / motion.fps)


def write_bvh(motion: Motion, rest_joints: np.ndarray, path: str | Path) -> Path:
    """Write ``motion_to_bvh`` atomically (temporary file + rename)."""
    path = Path(path)
    atomic_write_bytes(path, format_bvh(motion_to_bvh(motion, rest_joints)).encode())
    return path
