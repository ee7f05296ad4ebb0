"""The HUMOS training losses (HUMOS eq. 1-9) on the outputs of one cycle.

All reductions are means (over batch, frames and joints), not the sums of HUMOS eq. 2, so the
published weights (eq. 9) balance terms independently of T and of the batch size. Every
term is computed in float32, outside autocast.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Protocol

import torch
from torch import Tensor
from torch.nn import functional as F

from humos_sim.model.config import LossConfig
from humos_sim.model.cvae import CycleOutput, LatentDistribution
from humos_sim.physics.losses import FOOT_CONTACT_HEIGHT, physics_losses
from humos_sim.skeleton import FOOT_JOINTS, NUM_JOINTS

GEODESIC_EPS = 1e-7  # ours: keeps the sine's square root differentiable at zero angle


class PoseFn(Protocol):
    """Poses motions on per-sequence target bodies (continuous identities).

    ``pose_fn(identity_vectors [B, D], root_translation [B, T, 3], rotations [B, T, 22, 3, 3])
    -> (vertices [B, T, V, 3], joints [B, T, 22, 3], vertex_masses [B, V])``, differentiable
    in the translation and the (local, parent-relative) rotations.
    """

    def __call__(self, identity_vectors: Tensor, root_translation: Tensor,
                 rotations: Tensor) -> tuple[Tensor, Tensor, Tensor]: ...


class BankPoser(Protocol):
    """A bank of K pre-built target bodies (``humos_sim.body.BatchPoser``):
    ``identity_vectors [K, D]`` and ``pose(index [B], root_translation, rotations)`` with the
    same return value as :class:`PoseFn`."""

    identity_vectors: Tensor

    def pose(self, index: Tensor, root_translation: Tensor,
             rotations: Tensor) -> tuple[Tensor, Tensor, Tensor]: ...


@dataclasses.dataclass
class TargetBodies:
    """How M̂_A→B is posed on body B: a bank (targets are indices) or a continuous pose_fn."""

    pose_fn: PoseFn | None = None
    bank: BankPoser | None = None

    def __post_init__(self) -> None:
        if (self.pose_fn is None) == (self.bank is None):
            raise ValueError("TargetBodies needs exactly one of pose_fn and bank")

    @classmethod
    def wrap(cls, obj) -> "TargetBodies":
        """A BatchPoser-like bank (``identity_vectors`` + ``pose``) or a plain callable."""
        if isinstance(obj, TargetBodies):
            return obj
        if hasattr(obj, "identity_vectors") and hasattr(obj, "pose"):
            return cls(bank=obj)
        if callable(obj):
            return cls(pose_fn=obj)
        raise TypeError(f"expected a pose_fn callable or a BatchPoser-like bank, got {type(obj).__name__}")

    @property
    def bank_vectors(self) -> Tensor | None:
        return None if self.bank is None else self.bank.identity_vectors

    def pose(self, vectors: Tensor, index: Tensor | None, root: Tensor, rotations: Tensor):
        if self.bank is not None:
            if index is None:
                raise ValueError("a bank of bodies needs target indices")
            return self.bank.pose(index, root, rotations)
        return self.pose_fn(vectors, root, rotations)

    def foot_contact_heights(self, vectors: Tensor, index: Tensor | None, tolerance: float) -> Tensor:
        """[B, len(FOOT_JOINTS)] contact heights of the foot joints of each target body: the
        joint's height above the sole in the rest pose plus ``tolerance`` (as
        ``Body.foot_contact_heights``; an ankle joint stands ~8 cm above the sole, so an
        absolute threshold never fires). One rest frame is posed; no gradient flows."""
        batch = vectors.shape[0] if index is None else index.shape[0]
        eye = torch.eye(3, dtype=vectors.dtype, device=vectors.device)
        rotations = eye.expand(batch, 1, NUM_JOINTS, 3, 3)
        root = torch.zeros(batch, 1, 3, dtype=vectors.dtype, device=vectors.device)
        with torch.no_grad():
            vertices, joints, _ = self.pose(vectors, index, root, rotations)
        sole = vertices[:, 0, :, 2].amin(-1, keepdim=True)
        return joints[:, 0, list(FOOT_JOINTS), 2] - sole + tolerance


@dataclasses.dataclass
class FeatureCodec:
    """What the losses need to know about the motion features (humos_sim.data.features).

    ``split(features [..., F]) -> (root_translation [..., 3], rot6d [..., J, 6])``: the cycle
    loss compares these directly; ``to_pose(features [B, T, F]) -> (root_translation [B, T, 3],
    local rotations [B, T, 22, 3, 3])`` feeds the body model (differentiable, torch).
    """

    split: Callable[[Tensor], tuple[Tensor, Tensor]]
    to_pose: Callable[[Tensor], tuple[Tensor, Tensor]]
    rotation_6d_to_matrix: Callable[[Tensor], Tensor]


def geodesic_angle(r0: Tensor, r1: Tensor) -> Tensor:
    """Angle (rad) of R0 R1^T for rotation matrices [..., 3, 3] (HUMOS eq. 2, arccos((tr - 1)/2)).

    Computed as atan2(sin, cos) with sin from the skew part: same value as the arccos,
    but with finite gradients at 0 and π where arccos' derivative blows up.
    """
    rel = r0 @ r1.transpose(-1, -2)
    cos = 0.5 * (rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0)
    skew = torch.stack((rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                        rel[..., 1, 0] - rel[..., 0, 1]), -1)
    sin = 0.5 * torch.sqrt(skew.square().sum(-1) + GEODESIC_EPS**2)
    return torch.atan2(sin, cos)


def _mean_angle(rot_p: Tensor, rot_t: Tensor, codec: FeatureCodec) -> Tensor:
    """Mean geodesic angle between two sets of 6D rotations."""
    return geodesic_angle(codec.rotation_6d_to_matrix(rot_t), codec.rotation_6d_to_matrix(rot_p)).mean()


def rotation_loss(pred: Tensor, target: Tensor, codec: FeatureCodec) -> Tensor:
    """L_rot: mean geodesic angle between the 6D rotations of two feature tensors (HUMOS eq. 2)."""
    return _mean_angle(codec.split(pred)[1], codec.split(target)[1], codec)


def cycle_loss(pred: Tensor, target: Tensor, codec: FeatureCodec,
               pos_beta: float = LossConfig.pos_beta) -> dict[str, Tensor]:
    """L_cycle = L_rot + L_pos between M̂_A→A and M_A (HUMOS eq. 1-2; means, see module);
    L_pos is smooth L1 with β = ``pos_beta`` m (:attr:`LossConfig.pos_beta`)."""
    (root_p, rot_p), (root_t, rot_t) = codec.split(pred), codec.split(target)
    rot = _mean_angle(rot_p, rot_t, codec)
    pos = F.smooth_l1_loss(root_p, root_t, beta=pos_beta)
    return {"rot": rot, "pos": pos, "cycle": rot + pos}


def kl_to_standard_normal(latent: LatentDistribution) -> Tensor:
    """KL(N(μ, diag exp(logvar)) || N(0, I)), mean over batch and latent dims (TEMOS KLLoss)."""
    mu, logvar = latent.mu.float(), latent.logvar.float()
    return 0.5 * (mu.square() + logvar.exp() - 1.0 - logvar).mean()


def latent_l1(a: LatentDistribution, b: LatentDistribution) -> Tensor:
    """L_E = ||z_A - z_A→B||_1 (HUMOS eq. 8), mean over batch and latent dims."""
    return (a.z.float() - b.z.float()).abs().mean()


def total_loss(out: CycleOutput, target: Tensor, codec: FeatureCodec, cfg: LossConfig, fps: float,
               bodies: TargetBodies | None, target_vectors: Tensor,
               target_index: Tensor | None) -> tuple[Tensor, dict[str, Tensor]]:
    """The weighted sum of HUMOS eq. 9 and its terms (detached, for logging).

    The physics and dynamic-stability terms pose M̂_A→B on body B only when their weight is
    non-zero; they see float32 inputs.
    """
    terms = cycle_loss(out.motion_aa.float(), target.float(), codec, cfg.pos_beta)
    terms["kl"] = kl_to_standard_normal(out.latent_a) + kl_to_standard_normal(out.latent_ab)
    terms["latent"] = latent_l1(out.latent_a, out.latent_ab)
    total = cfg.cycle * terms["cycle"] + cfg.kl * terms["kl"] + cfg.latent * terms["latent"]
    if cfg.recon > 0:
        if out.motion_rec is None:
            raise ValueError("loss.recon > 0 needs the model's reconstruction (forward(..., reconstruct=True))")
        terms["recon"] = cycle_loss(out.motion_rec.float(), target.float(), codec, cfg.pos_beta)["cycle"]
        total = total + cfg.recon * terms["recon"]
    if cfg.content > 0:
        terms["content"] = rotation_loss(out.motion_ab.float(), target.float(), codec)
        total = total + cfg.content * terms["content"]
    if cfg.needs_body:
        if bodies is None:
            raise ValueError("loss.physics/loss.dyn > 0 need target bodies (a pose_fn or a bank)")
        terms.update(physics_terms(out.motion_ab.float(), codec, fps, cfg, bodies, target_vectors, target_index))
        total = total + cfg.physics * terms["physics"] + cfg.dyn * terms["dyn"]
    terms["total"] = total
    return total, {k: v.detach() for k, v in terms.items()}


def physics_terms(motion_ab: Tensor, codec: FeatureCodec, fps: float, cfg: LossConfig, bodies: TargetBodies,
                  target_vectors: Tensor, target_index: Tensor | None) -> dict[str, Tensor]:
    """L_physics = penetrate + float + slide and L_dyn of M̂_A→B on body B (HUMOS §3.3-3.4);
    ZMP over the mesh vertices with their masses (HUMOS §3.4); foot contact relative to each
    foot joint's rest height on body B (:meth:`TargetBodies.foot_contact_heights`).

    L_slide enters as the horizontal foot displacement per frame (m), the finite difference
    HUMOS calls the foot joints' velocity, without the 1/Δt: the same unit as penetrate
    and float, which eq. 9 weighs equally. In m/s (20× larger at 20 fps) it outweighs the
    float a body pays to lift its feet out of contact, and training learns to hover: the tiny
    overfit (``loop_test.py``) then floats a short body 8 cm and sinks a tall one 14 cm.
    """
    root, rotations = codec.to_pose(motion_ab)
    vectors = target_vectors.to(device=motion_ab.device, dtype=torch.float32)
    index = None if target_index is None else target_index.to(motion_ab.device)
    vertices, joints, masses = bodies.pose(vectors, index, root, rotations)
    contact = bodies.foot_contact_heights(vectors, index, FOOT_CONTACT_HEIGHT).float()[:, None, :]
    parts = physics_losses(vertices.float(), joints.float(), fps, points=vertices.float(),
                           masses=masses.float(), variant=cfg.zmp, contact_height=contact)
    slide = parts["slide"] / fps  # m per frame, see the docstring
    physics = parts["penetrate"] + parts["float"] + slide
    return {"penetrate": parts["penetrate"], "float": parts["float"], "slide": slide,
            "physics": physics, "dyn": parts["dynamic_stability"]}
