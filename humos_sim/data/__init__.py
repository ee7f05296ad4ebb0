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
from humos_sim.data.load import load_motion
from humos_sim.data.motion import (
    Motion,
    forward_kinematics,
    global_rotations,
    local_rotations,
    mean_root_speed,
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

__all__ = [
    "Motion", "load_motion", "forward_kinematics", "global_rotations", "local_rotations",
    "mean_root_speed", "canonicalize", "check_support", "filter_supported", "ground", "mirror",
    "pad_to_length", "resample", "split_clips", "encode", "decode", "motion_to_features",
    "features_to_motion", "FeatureStats", "ClipDataset", "build_clip_dataset", "FEATURE_DIM",
]
