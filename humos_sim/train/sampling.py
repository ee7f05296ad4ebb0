"""Deterministic data order and target-identity sampling for training.

Both are functions of (seed, position) only, so a resumed run draws exactly what an
uninterrupted one would, and every DDP rank agrees on the global batch before taking its
shard (``global_batch[rank::world_size]``): the result does not depend on the world size.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from humos_sim.body.identity import ANNY_FIELDS, SMPL_GENDERS
from humos_sim.model.config import TargetConfig

STEP_STREAM = 0x5EED  # salt separating the per-step generator from the data-order one (ours)


@dataclasses.dataclass
class ClipOrder:
    """An endless stream of clip indices: one seeded permutation per epoch, consumed in
    order; batches run across epoch boundaries, so a batch larger than the dataset is fine.

    The state is ``(epoch, position)`` — two integers in every checkpoint.
    """

    num_clips: int
    seed: int = 0
    epoch: int = 0
    position: int = 0

    def __post_init__(self) -> None:
        if self.num_clips < 1:
            raise ValueError(f"num_clips: expected >= 1, got {self.num_clips}")

    def permutation(self, epoch: int) -> np.ndarray:
        """The clip order of ``epoch`` (same for every process and every resume)."""
        return np.random.default_rng([self.seed, epoch]).permutation(self.num_clips)

    def next_batch(self, batch_size: int) -> np.ndarray:
        """The next ``batch_size`` global clip indices; advances the state."""
        out: list[np.ndarray] = []
        need = batch_size
        while need:
            perm = self.permutation(self.epoch)
            take = perm[self.position:self.position + need]
            out.append(take)
            need -= len(take)
            self.position += len(take)
            if self.position == self.num_clips:
                self.epoch, self.position = self.epoch + 1, 0
        return np.concatenate(out)

    def state_dict(self) -> dict:
        return {"num_clips": self.num_clips, "seed": self.seed, "epoch": self.epoch, "position": self.position}

    def load_state_dict(self, state: dict) -> None:
        if int(state["num_clips"]) != self.num_clips:
            raise ValueError(
                f"checkpoint data order is for {state['num_clips']} clips, the dataset has {self.num_clips}: "
                "the training data changed since the checkpoint")
        self.seed, self.epoch, self.position = int(state["seed"]), int(state["epoch"]), int(state["position"])


def step_generator(seed: int, step: int) -> torch.Generator:
    """A CPU generator that depends only on (seed, step): per-step draws need no saved state."""
    words = np.random.SeedSequence([seed, STEP_STREAM, step]).generate_state(2, dtype=np.uint32)
    return torch.Generator().manual_seed(int(words[0]) << 32 | int(words[1]))


def sample_anny_adults(count: int, cfg: TargetConfig, generator: torch.Generator) -> torch.Tensor:
    """[count, 6] realistic adult anny phenotypes in ``ANNY_FIELDS`` order (see TargetConfig)."""
    u = torch.rand(count, len(ANNY_FIELDS), generator=generator, dtype=torch.float64)
    out = torch.empty_like(u)
    gender = ANNY_FIELDS.index("gender")
    age = ANNY_FIELDS.index("age")
    out[:, gender] = (u[:, gender] < 0.5).double() if cfg.gender == "binary" else u[:, gender]
    out[:, age] = cfg.age_low + (cfg.age_high - cfg.age_low) * u[:, age]
    shape = [i for i in range(len(ANNY_FIELDS)) if i not in (gender, age)]
    if cfg.shape_beta == 1.0:
        unit = u[:, shape]
    else:
        unit = _beta_sample(cfg.shape_beta, (count, len(shape)), generator)
    out[:, shape] = cfg.shape_low + (cfg.shape_high - cfg.shape_low) * unit
    return out


def sample_smpl_identities(count: int, num_betas: int, cfg: TargetConfig, generator: torch.Generator) -> torch.Tensor:
    """[count, num_betas + 3]: betas ~ N(0, std²) and a male/female one-hot (never neutral)."""
    betas = cfg.smpl_beta_std * torch.randn(count, num_betas, generator=generator, dtype=torch.float64)
    female = torch.rand(count, generator=generator, dtype=torch.float64) < 0.5
    onehot = torch.zeros(count, len(SMPL_GENDERS), dtype=torch.float64)
    onehot[:, SMPL_GENDERS.index("male")] = (~female).double()
    onehot[:, SMPL_GENDERS.index("female")] = female.double()
    return torch.cat([betas, onehot], dim=1)


def _beta_sample(a: float, shape: tuple[int, int], generator: torch.Generator) -> torch.Tensor:
    """Beta(a, a) samples; numpy draws them from a seed taken from ``generator`` (torch's
    Beta distribution takes no generator)."""
    rng = np.random.default_rng(int(torch.randint(0, 2**62, (1,), generator=generator)))
    return torch.from_numpy(rng.beta(a, a, size=shape))


@dataclasses.dataclass
class Targets:
    """The target identities of one global batch."""

    vectors: torch.Tensor
    """[B, identity_dim] float64 conditioning vectors I_B."""
    index: torch.Tensor | None
    """[B] long bank indices when the targets come from a bank of K bodies, else None."""


class TargetSampler:
    """Draws I_B for a batch (HUMOS §3.2): from a bank of K pre-built bodies when one is given
    (indices uniform in [0, K)); otherwise a ``shuffle_fraction`` of the batch's own source
    identities, shuffled, and the rest from the adult distribution of :class:`TargetConfig`."""

    def __init__(self, cfg: TargetConfig, identity_dim: int, backend: str = "anny",
                 bank: torch.Tensor | None = None):
        if backend == "anny" and identity_dim != len(ANNY_FIELDS) and bank is None:
            raise ValueError(f"anny identities have {len(ANNY_FIELDS)} values, config says {identity_dim}")
        if bank is not None and (bank.ndim != 2 or bank.shape[1] != identity_dim or len(bank) == 0):
            raise ValueError(f"bank: expected [K, {identity_dim}], got {tuple(bank.shape)}")
        self.cfg, self.identity_dim, self.backend = cfg, identity_dim, backend
        self.bank = None if bank is None else bank.detach().to("cpu", torch.float64)

    def sample(self, sources: torch.Tensor, generator: torch.Generator) -> Targets:
        """Targets for the global batch whose source identities are ``sources`` [B, D]."""
        count = len(sources)
        if self.bank is not None:
            index = torch.randint(len(self.bank), (count,), generator=generator)
            return Targets(self.bank[index], index)
        if self.backend == "anny":
            drawn = sample_anny_adults(count, self.cfg, generator)
        else:
            drawn = sample_smpl_identities(count, self.identity_dim - len(SMPL_GENDERS), self.cfg, generator)
        shuffled = sources.detach().to("cpu", torch.float64)[torch.randperm(count, generator=generator)]
        use_shuffled = torch.rand(count, generator=generator) < self.cfg.shuffle_fraction
        return Targets(torch.where(use_shuffled[:, None], shuffled, drawn), None)
