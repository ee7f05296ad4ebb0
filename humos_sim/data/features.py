"""Network features of a motion (HUMOS §3) and the training clip dataset.

Per frame: the root translation (3) and, in the 6D representation of Zhou et al. (first two
columns of each matrix), the global root orientation followed by the root-relative rotation
``R_root^T G_j`` of each other joint j (G_j its world rotation): 3 + 22 x 6 = 135 numbers.
HUMOS found root-relative rotations train more stably than parent-relative ones.

The conversions run on numpy arrays or (batched, on any device, differentiable) torch
tensors; decoding maps 6D back by Gram-Schmidt.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import torch

from humos_sim.data import preprocess
from humos_sim.data.load import load_motion
from humos_sim.data.motion import Motion, global_rotations, local_rotations, write_atomic
from humos_sim.data.rotations import array_module, matrix_to_rotation_6d, rotation_6d_to_matrix
from humos_sim.errors import InputError
from humos_sim.skeleton import NUM_JOINTS

ROOT_DIM = 3
ROT_DIM = 6
FEATURE_DIM = ROOT_DIM + NUM_JOINTS * ROT_DIM  # 135
# Features whose dataset std falls below this are divided by 1 instead (constant features,
# e.g. identity collars of DeepMimic clips); our choice.
STD_FLOOR = 1e-6
STATS_FORMAT = "humos-sim-feature-stats"


def local_to_root_relative(rotations):
    """Local rotations [..., 22, 3, 3] -> root orientation (index 0) and R_root^T G_j."""
    xp = array_module(rotations)
    g = global_rotations(rotations)
    root = g[..., :1, :, :]
    rel = root.swapaxes(-1, -2) @ g[..., 1:, :, :]
    return xp.concatenate((root, rel), -3)


def root_relative_to_local(rel):
    """Inverse of ``local_to_root_relative``."""
    xp = array_module(rel)
    root = rel[..., :1, :, :]
    g = xp.concatenate((root, root @ rel[..., 1:, :, :]), -3)
    return local_rotations(g)


def encode(root_translation, rotations):
    """Root translation [..., 3] and local rotations [..., 22, 3, 3] -> features [..., 135]."""
    xp = array_module(rotations)
    d6 = matrix_to_rotation_6d(local_to_root_relative(rotations))
    flat = d6.reshape(tuple(d6.shape[:-2]) + (NUM_JOINTS * ROT_DIM,))
    return xp.concatenate((root_translation, flat), -1)


def decode(features):
    """Features [..., 135] -> (root translation [..., 3], local rotations [..., 22, 3, 3])."""
    if features.shape[-1] != FEATURE_DIM:
        raise InputError(f"field 'features': expected last dimension {FEATURE_DIM}, got {features.shape[-1]}")
    root = features[..., :ROOT_DIM]
    d6 = features[..., ROOT_DIM:].reshape(tuple(features.shape[:-1]) + (NUM_JOINTS, ROT_DIM))
    return root, root_relative_to_local(rotation_6d_to_matrix(d6))


def motion_to_features(motion: Motion) -> np.ndarray:
    """A Motion's features, (T, 135) float64."""
    return encode(motion.root_translation, motion.rotations)


def features_to_motion(features, fps: float, name: str = "", source_identity=None) -> Motion:
    """A Motion from features (T, 135) (numpy or torch; rotations re-orthonormalised)."""
    root, rot = decode(features)
    if not isinstance(root, np.ndarray):
        root, rot = root.detach().cpu().double().numpy(), rot.detach().cpu().double().numpy()
    return Motion(root_translation=root, rotations=rot, fps=fps, name=name,
                  source_identity=source_identity)


# ---- normalisation -----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class FeatureStats:
    """Per-feature mean and std (FEATURE_DIM,) of a dataset, float64 numpy."""

    mean: np.ndarray
    std: np.ndarray
    count: int

    def __post_init__(self) -> None:
        for field in ("mean", "std"):
            arr = np.asarray(getattr(self, field), dtype=np.float64)
            if arr.shape != (FEATURE_DIM,) or not np.all(np.isfinite(arr)):
                raise InputError(f"field {field!r}: expected {FEATURE_DIM} finite numbers, got shape {arr.shape}")
            object.__setattr__(self, field, arr)
        if np.any(self.std <= 0.0):
            raise InputError("field 'std': expected positive values")

    @classmethod
    def compute(cls, features, mask=None) -> "FeatureStats":
        """From features [N, T, D] (or [M, D]); ``mask`` [N, T] selects the real frames."""
        x = features.detach().cpu().double().numpy() if not isinstance(features, np.ndarray) else features
        x = x.reshape(-1, FEATURE_DIM)
        if mask is not None:
            m = mask.detach().cpu().numpy() if not isinstance(mask, np.ndarray) else mask
            x = x[m.reshape(-1).astype(bool)]
        if x.shape[0] < 2:
            raise InputError("field 'features': need at least 2 frames for statistics")
        std = x.std(axis=0)
        return cls(mean=x.mean(axis=0), std=np.where(std < STD_FLOOR, 1.0, std), count=int(x.shape[0]))

    def normalize(self, features):
        """(x - mean) / std, numpy or torch (on the features' device and dtype)."""
        mean, std = self._like(features)
        return (features - mean) / std

    def denormalize(self, features):
        mean, std = self._like(features)
        return features * std + mean

    def _like(self, x):
        if isinstance(x, np.ndarray):
            return self.mean, self.std
        return (x.new_tensor(self.mean), x.new_tensor(self.std))

    def save(self, path: str | os.PathLike) -> Path:
        """Write an ``.npz`` (``format``, ``mean``, ``std``, ``count``) atomically."""
        path = Path(path)
        arrays = dict(format=np.array(STATS_FORMAT), mean=self.mean, std=self.std, count=np.array(self.count))
        write_atomic(path, lambda f: np.savez(f, **arrays))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "FeatureStats":
        path = Path(path)
        if not path.is_file():
            raise InputError(f"feature statistics file {str(path)!r} does not exist")
        with np.load(path, allow_pickle=False) as data:
            if "format" not in data.files or str(data["format"]) != STATS_FORMAT:
                raise InputError(f"{str(path)!r}: field 'format': expected {STATS_FORMAT!r}")
            return cls(mean=data["mean"], std=data["std"], count=int(data["count"]))

    def to_json(self) -> str:
        return json.dumps({"format": STATS_FORMAT, "mean": self.mean.tolist(),
                           "std": self.std.tolist(), "count": self.count})


# ---- dataset -------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class ClipDataset:
    """Fixed-length training clips as torch tensors.

    ``features`` [N, T, 135], ``root_translation`` [N, T, 3], ``rotations`` [N, T, 22, 3, 3],
    ``mask`` [N, T] bool (False on padding frames); ``names`` and ``identities`` per clip.
    """

    features: torch.Tensor
    root_translation: torch.Tensor
    rotations: torch.Tensor
    mask: torch.Tensor
    names: tuple[str, ...]
    identities: tuple

    def __len__(self) -> int:
        return int(self.features.shape[0])

    def stats(self) -> FeatureStats:
        return FeatureStats.compute(self.features, self.mask)


def build_clip_dataset(motions, frames: int = 200, fps: float = 20.0, mirror: bool = True,
                       canonicalize: bool = True, stride: int | None = None, body=None,
                       filter_support: bool = False, dtype=None) -> ClipDataset:
    """Motions (or specs for ``load_motion``) -> clips of ``frames`` frames at ``fps``.

    Per motion: resample to ``fps``; with a ``body``, ground it for that body (and, with
    ``filter_support``, drop it if it fails HUMOS's support filter, logged); split into
    windows of ``frames`` (HUMOS §4.1: T = 200 at 20 fps), padding the last by repeating its
    final frame; canonicalise each window to its first frame; add mirrored copies.
    """
    dtype = torch.float32 if dtype is None else dtype
    clips, names, identities = [], [], []
    for item in motions:
        motion = item if isinstance(item, Motion) else load_motion(item)
        motion = preprocess.resample(motion, fps)
        if body is not None:
            motion = preprocess.ground(motion, body)
            if filter_support and not preprocess.filter_supported([motion], body):
                continue
        variants = [motion, preprocess.mirror(motion)] if mirror else [motion]
        for variant in variants:
            for clip in preprocess.split_clips(variant, frames, stride):
                m = preprocess.canonicalize(clip.motion) if canonicalize else clip.motion
                clips.append((m, clip.valid_frames))
                names.append(f"{variant.name}@{clip.start}")
                identities.append(variant.source_identity)
    if not clips:
        raise InputError("no clips: every motion was filtered out or the list is empty")
    root = np.stack([m.root_translation for m, _ in clips])
    rot = np.stack([m.rotations for m, _ in clips])
    mask = np.arange(frames)[None, :] < np.array([n for _, n in clips])[:, None]
    feats = encode(root, rot)
    return ClipDataset(
        features=torch.as_tensor(feats, dtype=dtype),
        root_translation=torch.as_tensor(root, dtype=dtype),
        rotations=torch.as_tensor(rot, dtype=dtype),
        mask=torch.as_tensor(mask),
        names=tuple(names),
        identities=tuple(identities),
    )
