"""Motion data: the Motion type, loaders (ours, AMASS, DeepMimic), preprocessing, features.

``load_motion(spec)`` accepts everything a command-line ``MOTION`` argument may be:
``deepmimic:<clip>`` (vendored clips, ``deepmimic.CLIPS``), a ``.npz`` in our format or in
AMASS layout (told apart by their keys), a DeepMimic ``.txt`` clip, a ``.bvh`` file (joints
matched by name, axes and units detected: ``humos_sim.data.bvh``), a ``.npy`` of SMPL-22 joint
positions (T, 22, 3) at 20 fps (HumanML3D's ``new_joints``; rotations by inverse kinematics:
``humos_sim.data.joints``), or a ``Motion``.

Network features (``encode``, ``decode``, ``FeatureStats``, ``build_clip_dataset``) work
on numpy arrays and torch tensors alike; see ``humos_sim.data.features``.
"""

from __future__ import annotations

from pathlib import Path

from humos_sim.data import amass, bvh, deepmimic, joints
from humos_sim.data.features import (
    FEATURE_DIM,
    ClipDataset,
    FeatureStats,
    build_clip_dataset,
    decode,
    encode,
    features_to_motion,
    motion_to_features,
)
from humos_sim.data.motion import (
    Motion,
    forward_kinematics,
    from_npz_arrays,
    global_rotations,
    local_rotations,
    mean_root_speed,
    read_npz,
)
from humos_sim.data.preprocess import (
    canonicalize,
    check_support,
    filter_supported,
    ground,
    mirror,
    pad_to_length,
    resample,
    split_clips,
)
from humos_sim.errors import InputError

__all__ = [
    "Motion", "load_motion", "forward_kinematics", "global_rotations", "local_rotations",
    "mean_root_speed", "canonicalize", "check_support", "filter_supported", "ground", "mirror",
    "pad_to_length", "resample", "split_clips", "encode", "decode", "motion_to_features",
    "features_to_motion", "FeatureStats", "ClipDataset", "build_clip_dataset", "FEATURE_DIM",
]


def load_motion(spec) -> Motion:
    """A Motion from ``deepmimic:<clip>``, an ``.npz`` (ours or AMASS), a DeepMimic ``.txt``,
    or a Motion (returned as is). Bad input raises ``InputError``."""
    if isinstance(spec, Motion):
        return spec
    text = str(spec)
    if text.startswith(deepmimic.PREFIX):
        return deepmimic.load_deepmimic(text)
    path = Path(text)
    if path.suffix == ".npz":
        return _load_npz(path)
    if path.suffix == ".txt" and path.is_file():
        return deepmimic.load_deepmimic(path)
    if path.suffix.lower() == ".bvh":
        return bvh.load_bvh(path)
    if path.suffix.lower() == ".npy":
        return joints.load_positions(path)
    raise InputError(
        f"motion {text!r}: expected deepmimic:<clip> (one of {', '.join(deepmimic.CLIPS)}), "
        "a .npz file (humos-sim or AMASS), a DeepMimic .txt clip, a .bvh file or a .npy of joint positions"
    )


def _load_npz(path: Path) -> Motion:
    arrays = read_npz(path)
    if "format" in arrays:
        return from_npz_arrays(arrays, str(path))
    if amass.is_amass(arrays):
        return amass.load_amass(path)
    raise InputError(
        f"motion file {str(path)!r}: neither a humos-sim motion (field 'format') nor AMASS "
        f"(fields {list(amass.REQUIRED_KEYS)}); found fields {sorted(arrays)}"
    )
