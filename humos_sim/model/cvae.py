"""The HUMOS identity-conditioned transformer c-VAE (HUMOS §3.1, Fig. 2).

Encoder (TEMOS-style, conditioned on identity): the identity vector is projected by a linear
layer (to ``identity_proj_dim`` = 64) and concatenated with the motion features of every
frame; a linear layer lifts each frame to the transformer width d; two learned distribution
tokens (μ, log Σ) are prepended; sinusoidal positional encodings are added (as TEMOS does;
HUMOS says "concatenate", the TEMOS code adds); a transformer encoder runs and the two
token outputs are μ and the log-variance of a diagonal Gaussian. ``z = μ + exp(logvar/2) ε``
(reparameterisation).

Decoder: T sinusoidal positional encodings are the queries; the memory is two tokens,
``[z, W · proj(I_B)]`` (the latent code and the projected target identity lifted to d — the
HUMOS's "concatenated combination of latent vectors and identity features serves as the
key-value pair"); a transformer decoder and a linear output layer give T frames of motion
features (root translation + 6D rotations). The identity projection is shared by encoder and
decoder (one "projected I" in Fig. 2).

Features are normalised inside the model with per-feature ``feature_mean``/``feature_std``
buffers (set from the training data, saved in the state dict; identity by default), so callers
always see physical units.
"""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import Tensor, nn

from humos_sim.model.config import ModelConfig

PE_BASE = 10000.0  # sinusoidal positional encoding base (Vaswani et al. 2017; TEMOS)


@dataclasses.dataclass
class LatentDistribution:
    """A diagonal Gaussian over the latent and the sample drawn from it."""

    mu: Tensor
    """[B, d] mean."""
    logvar: Tensor
    """[B, d] log-variance (the "Σ" token)."""
    z: Tensor
    """[B, d] sample (or ``mu`` when not sampling)."""


@dataclasses.dataclass
class CycleOutput:
    """Everything one training forward produces (HUMOS Fig. 2)."""

    motion_ab: Tensor
    """[B, T, F] M̂_A→B = D(z_A, I_B)."""
    motion_aa: Tensor
    """[B, T, F] M̂_A→A = D(E(M̂_A→B, I_B), I_A)."""
    latent_a: LatentDistribution
    """E(M_A, I_A)."""
    latent_ab: LatentDistribution
    """E(M̂_A→B, I_B)."""
    motion_rec: Tensor | None = None
    """[B, T, F] D(z_A, I_A), the plain auto-encoding (only when asked for)."""


def sinusoidal_encoding(length: int, width: int, device=None, dtype=torch.float32) -> Tensor:
    """[length, width] sinusoidal positional encodings (sin on even, cos on odd channels)."""
    position = torch.arange(length, device=device, dtype=torch.float32)[:, None]
    div = torch.exp(torch.arange(0, width, 2, device=device, dtype=torch.float32) * (-math.log(PE_BASE) / width))
    pe = torch.zeros(length, width, device=device, dtype=torch.float32)
    pe[:, 0::2] = torch.sin(position * div)
    pe[:, 1::2] = torch.cos(position * div)
    return pe.to(dtype)


class MotionEncoder(nn.Module):
    """E(M, I) -> (μ, logvar): identity-conditioned TEMOS encoder."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        d = cfg.latent_dim
        self.input = nn.Linear(cfg.feature_dim + cfg.identity_proj_dim, d)
        self.tokens = nn.Parameter(torch.randn(2, d))  # μ and Σ distribution tokens (TEMOS)
        self.dropout = nn.Dropout(cfg.dropout)
        layer = nn.TransformerEncoderLayer(
            d, cfg.num_heads, cfg.ff_size, cfg.dropout, activation=cfg.activation, batch_first=True)
        self.transformer = nn.TransformerEncoder(layer, cfg.encoder_layers, enable_nested_tensor=False)

    def forward(self, features: Tensor, identity_proj: Tensor) -> tuple[Tensor, Tensor]:
        """``features`` [B, T, F] (normalised), ``identity_proj`` [B, P] -> μ, logvar [B, d]."""
        batch, frames, _ = features.shape
        ident = identity_proj[:, None, :].expand(batch, frames, identity_proj.shape[-1])
        x = self.input(torch.cat([features, ident], dim=-1))
        tokens = self.tokens[None].expand(batch, 2, x.shape[-1]).to(x.dtype)
        seq = torch.cat([tokens, x], dim=1)
        seq = self.dropout(seq + sinusoidal_encoding(frames + 2, seq.shape[-1], seq.device, seq.dtype))
        out = self.transformer(seq)
        return out[:, 0], out[:, 1]


class MotionDecoder(nn.Module):
    """D(z, I) -> features: T positional queries attending to [z, projected identity]."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        d = cfg.latent_dim
        self.identity_token = nn.Linear(cfg.identity_proj_dim, d)
        self.dropout = nn.Dropout(cfg.dropout)
        layer = nn.TransformerDecoderLayer(
            d, cfg.num_heads, cfg.ff_size, cfg.dropout, activation=cfg.activation, batch_first=True)
        self.transformer = nn.TransformerDecoder(layer, cfg.decoder_layers)
        self.output = nn.Linear(d, cfg.feature_dim)

    def forward(self, z: Tensor, identity_proj: Tensor, frames: int) -> Tensor:
        """``z`` [B, d], ``identity_proj`` [B, P] -> normalised features [B, frames, F]."""
        ident = self.identity_token(identity_proj)
        memory = torch.stack([z.to(ident.dtype), ident], dim=1)
        queries = sinusoidal_encoding(frames, z.shape[-1], z.device, memory.dtype)
        queries = self.dropout(queries[None].expand(z.shape[0], frames, z.shape[-1]))
        hidden = self.transformer(queries, memory)
        # The output layer runs in float32 even under autocast: root translations of metres
        # need more than bf16's 8 mantissa bits before the physics terms see them.
        with torch.autocast(device_type=hidden.device.type, enabled=False):
            return self.output(hidden.float())


class HumosCVAE(nn.Module):
    """The HUMOS c-VAE: ``encode``, ``decode`` and the training ``forward`` (one cycle)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        cfg.validate()
        self.config = cfg
        self.identity_projection = nn.Linear(cfg.identity_dim, cfg.identity_proj_dim)
        self.encoder = MotionEncoder(cfg)
        self.decoder = MotionDecoder(cfg)
        self.register_buffer("feature_mean", torch.zeros(cfg.feature_dim))
        self.register_buffer("feature_std", torch.ones(cfg.feature_dim))

    # ---- normalisation -------------------------------------------------------------------
    def set_normalization(self, mean: Tensor, std: Tensor, min_std: float = 1e-2) -> None:
        """Per-feature statistics of the training data; ``std`` is floored at ``min_std``
        (constant features, e.g. a canonicalised first frame, must not blow up)."""
        with torch.no_grad():
            self.feature_mean.copy_(mean.to(self.feature_mean))
            self.feature_std.copy_(std.to(self.feature_std).clamp_min(min_std))

    def _normalize(self, features: Tensor) -> Tensor:
        return (features.float() - self.feature_mean) / self.feature_std

    def _denormalize(self, features: Tensor) -> Tensor:
        return features.float() * self.feature_std + self.feature_mean

    # ---- the two halves ---------------------------------------------------------------------
    def encode(self, features: Tensor, identity: Tensor, sample: bool = True) -> LatentDistribution:
        """E(M, I): ``features`` [B, T, F] in physical units, ``identity`` [B, identity_dim].
        ``sample=False`` returns z = μ (deterministic retargeting)."""
        self._check(features, identity)
        mu, logvar = self.encoder(self._normalize(features), self.identity_projection(identity.float()))
        mu, logvar = mu.float(), logvar.float()
        z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu) if sample else mu
        return LatentDistribution(mu=mu, logvar=logvar, z=z)

    def decode(self, z: Tensor, identity: Tensor, frames: int) -> Tensor:
        """D(z, I): [B, d], [B, identity_dim] -> features [B, frames, F] in physical units."""
        if z.ndim != 2 or z.shape[-1] != self.config.latent_dim:
            raise ValueError(f"z: expected [B, {self.config.latent_dim}], got {tuple(z.shape)}")
        if identity.shape != (z.shape[0], self.config.identity_dim):
            raise ValueError(f"identity: expected [{z.shape[0]}, {self.config.identity_dim}], "
                             f"got {tuple(identity.shape)}")
        out = self.decoder(z, self.identity_projection(identity.float()), int(frames))
        return self._denormalize(out)

    def forward(self, features_a: Tensor, identity_a: Tensor, identity_b: Tensor,
                reconstruct: bool = False) -> CycleOutput:
        """One self-supervised cycle (HUMOS §3.2): z_A = E(M_A, I_A); M̂_A→B = D(z_A, I_B);
        M̂_A→A = D(E(M̂_A→B, I_B), I_A); with ``reconstruct`` also D(z_A, I_A). A single
        forward, so DistributedDataParallel sees every parameter use of the step."""
        frames = features_a.shape[1]
        latent_a = self.encode(features_a, identity_a)
        motion_ab = self.decode(latent_a.z, identity_b, frames)
        latent_ab = self.encode(motion_ab, identity_b)
        motion_aa = self.decode(latent_ab.z, identity_a, frames)
        motion_rec = self.decode(latent_a.z, identity_a, frames) if reconstruct else None
        return CycleOutput(motion_ab=motion_ab, motion_aa=motion_aa, latent_a=latent_a, latent_ab=latent_ab,
                           motion_rec=motion_rec)

    def _check(self, features: Tensor, identity: Tensor) -> None:
        cfg = self.config
        if features.ndim != 3 or features.shape[-1] != cfg.feature_dim:
            raise ValueError(f"features: expected [B, T, {cfg.feature_dim}], got {tuple(features.shape)}")
        if identity.shape != (features.shape[0], cfg.identity_dim):
            raise ValueError(
                f"identity: expected [{features.shape[0]}, {cfg.identity_dim}], got {tuple(identity.shape)}")


def parameter_count(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
