"""Training clips: motions -> ``humos_sim.data.build_clip_dataset`` (20 fps, T-frame windows,
canonicalised, mirrored, features) -> tensors with a source identity per clip.

``default_source_identity`` is the hook for the source identity I_A: a motion's own
``source_identity`` when it has one (AMASS betas; for the DeepMimic clips the phenotype whose
skeleton best fits their bone lengths, ``humos_sim.data.deepmimic``), else the adult-male
preset. Each motion is grounded on that source body and, as in HUMOS §4.1, dropped when it
fails the support filter (``DataConfig.ground`` / ``support_filter``).

Padding frames (short motions are padded by repeating their last frame, HUMOS §4.1) are kept:
they are a body standing still in that pose, a valid motion for every loss term.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import torch

from humos_sim.body import load_body
from humos_sim.body.identity import Identity
from humos_sim.data import deepmimic, load_motion, preprocess
from humos_sim.data.features import build_clip_dataset
from humos_sim.data.motion import Motion
from humos_sim.errors import InputError
from humos_sim.model.config import DataConfig
from humos_sim.train.synthetic import synthetic_motions

DEFAULT_SOURCE_PRESET = "adult-male"  # ours: for motions that carry no source identity


@dataclasses.dataclass
class ClipSet:
    """Fixed-length training clips as tensors."""

    features: torch.Tensor
    """[N, T, F] float32 motion features (humos_sim.data.features layout)."""
    identities: torch.Tensor
    """[N, D] float64 source identity vectors I_A."""
    names: list[str]
    """N clip names (``motion@start``; mirrored copies carry ``+mirror``)."""
    fps: float
    mask: torch.Tensor | None = None
    """[N, T] bool, False on padding frames (used for the normalisation statistics only)."""

    def __post_init__(self) -> None:
        n = len(self.features)
        if n == 0:
            raise ValueError("the training set is empty")
        if self.features.ndim != 3 or self.identities.shape[0] != n or len(self.names) != n:
            raise ValueError(
                f"inconsistent clip set: features {tuple(self.features.shape)}, "
                f"identities {tuple(self.identities.shape)}, {len(self.names)} names")

    def __len__(self) -> int:
        return len(self.features)

    def statistics(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-feature mean and std over the real (unpadded) frames of all clips."""
        flat = self.features.reshape(-1, self.features.shape[-1]).double()
        if self.mask is not None:
            flat = flat[self.mask.reshape(-1)]
        return flat.mean(0).float(), flat.std(0, unbiased=False).float()

    def subset(self, index) -> "ClipSet":
        index = list(index)
        mask = None if self.mask is None else self.mask[index]
        return ClipSet(self.features[index], self.identities[index], [self.names[i] for i in index], self.fps, mask)


def default_source_identity(motion: Motion) -> Identity:
    """Hook: who performed ``motion`` (see the module docstring)."""
    return motion.source_identity or Identity.preset(DEFAULT_SOURCE_PRESET)


def load_training_motions(cfg: DataConfig, seed: int = 0) -> list[Motion]:
    """The raw motions of a run: procedural walks, or all DeepMimic clips + ``cfg.motions``."""
    if cfg.source == "synthetic":
        return synthetic_motions(cfg.synthetic_clips, cfg.clip_frames, cfg.fps, seed=seed)

    specs = [f"{deepmimic.PREFIX}{name}" for name in deepmimic.CLIPS] + list(cfg.motions)
    return [load_motion(spec) for spec in specs]


def ground_on_source_bodies(motions: list[Motion], resolution: str = "low",
                            support_filter: bool = True) -> list[Motion]:
    """Each motion grounded on its source identity's body; with ``support_filter``, those
    failing HUMOS's support filter (§4.1) are dropped (logged with the reason)."""
    kept = []
    for motion in motions:
        body = load_body(motion.source_identity, resolution)
        grounded = [preprocess.ground(motion, body)]
        kept.extend(preprocess.filter_supported(grounded, body) if support_filter else grounded)
    if not kept:
        raise InputError("data.ground: every training motion failed the support filter")
    return kept


def build_clip_set(cfg: DataConfig, source_identity: Callable[[Motion], Identity] = default_source_identity,
                   seed: int = 0) -> ClipSet:
    """The training tensors of a data config (see the module docstring)."""
    motions = [m.replace(source_identity=source_identity(m)) for m in load_training_motions(cfg, seed=seed)]
    if cfg.ground and cfg.source != "synthetic":
        motions = ground_on_source_bodies(motions, support_filter=cfg.support_filter)
    dataset = build_clip_dataset(motions, frames=cfg.clip_frames, fps=cfg.fps, mirror=cfg.mirror,
                                 stride=cfg.clip_stride or None, dtype=torch.float32)
    identities = torch.tensor([identity.vector() for identity in dataset.identities], dtype=torch.float64)
    return ClipSet(dataset.features, identities, list(dataset.names), cfg.fps, dataset.mask)
