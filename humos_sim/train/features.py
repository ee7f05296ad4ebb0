"""The motion features of humos_sim.data.features, seen from the losses and the commands.

Layout (humos_sim.data.features): root translation (3), then per joint the 6D (two first
columns) of the global root orientation and of the root-relative rotations R_root^T G_j.
The cycle loss compares those 6D rotations directly (HUMOS eq. 2); the body model needs local
rotations, which ``decode`` gives.
"""

from __future__ import annotations

from torch import Tensor

from humos_sim.data.features import FEATURE_DIM, ROOT_DIM, ROT_DIM, decode, features_to_motion, motion_to_features
from humos_sim.data.rotations import rotation_6d_to_matrix
from humos_sim.train.losses import FeatureCodec

__all__ = ["FEATURE_DIM", "encode_motion", "feature_codec", "features_to_motion", "split_features"]


def split_features(features: Tensor) -> tuple[Tensor, Tensor]:
    """Features [..., F] -> root translation [..., 3] and 6D rotations [..., J, 6]."""
    root = features[..., :ROOT_DIM]
    rot6d = features[..., ROOT_DIM:].reshape(*features.shape[:-1], -1, ROT_DIM)
    return root, rot6d


def feature_codec() -> FeatureCodec:
    """The :class:`FeatureCodec` of the humos_sim.data.features layout."""
    return FeatureCodec(split=split_features, to_pose=decode, rotation_6d_to_matrix=rotation_6d_to_matrix)


def encode_motion(motion):
    """A Motion's (T, F) features (float64 numpy)."""
    return motion_to_features(motion)
