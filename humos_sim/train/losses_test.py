import math

import numpy as np
import pytest
import torch

from humos_sim.body import BatchPoser
from humos_sim.data.features import encode
from humos_sim.data.rotations import axis_angle_to_matrix
from humos_sim.model.config import LossConfig
from humos_sim.model.cvae import CycleOutput, LatentDistribution
from humos_sim.physics.losses import slide
from humos_sim.train.features import feature_codec
from humos_sim.train.losses import (
    TargetBodies,
    cycle_loss,
    geodesic_angle,
    kl_to_standard_normal,
    latent_l1,
    physics_terms,
    total_loss,
)
from humos_sim.train.synthetic import SyntheticBank, SyntheticPoser, synthetic_motions

ADULT = [0.0, 2 / 3, 0.5, 0.5, 0.5, 0.5]


def _features(n=2, frames=12):
    motions = synthetic_motions(n, frames, 20.0, seed=1)
    root = torch.tensor(np.stack([m.root_translation for m in motions]), dtype=torch.float32)
    rot = torch.tensor(np.stack([m.rotations for m in motions]), dtype=torch.float32)
    return encode(root, rot)


def test_geodesic_angle_matches_known_angles_with_finite_gradients():
    angles = torch.tensor([0.0, 0.3, 1.5, 3.0], dtype=torch.float64)
    axis = torch.nn.functional.normalize(torch.tensor([[0.3, -0.5, 0.8]], dtype=torch.float64), dim=-1)
    r = axis_angle_to_matrix(axis * angles[:, None])
    eye = torch.eye(3, dtype=torch.float64).expand(4, 3, 3)
    got = geodesic_angle(r, eye)
    assert torch.allclose(got, angles, atol=1e-6)
    x = (axis * angles[:, None]).requires_grad_(True)
    geodesic_angle(axis_angle_to_matrix(x), eye).sum().backward()
    assert torch.isfinite(x.grad).all()


def test_cycle_loss_zero_on_itself_and_positive_otherwise():
    codec = feature_codec()
    feats = _features()
    same = cycle_loss(feats, feats, codec)
    assert same["rot"] < 1e-3 and same["pos"] == 0
    moved = feats.clone()
    moved[..., :3] += 0.1
    assert cycle_loss(moved, feats, codec)["pos"] > 0


def test_root_term_is_the_l1_norm_of_seed_eq_2_above_its_beta():
    # A 4 cm root error along x on every frame: L1 gives (0.04 - β/2) / 3 per coordinate mean
    # and a gradient of sign(e) / N, as strong as for a large error (torch's β = 1 m would give
    # 0.04² / 6 and a gradient 25x weaker).
    codec = feature_codec()
    feats = _features().double()
    moved = feats.clone().requires_grad_(True)
    with torch.no_grad():
        moved[..., 0] += 0.04
    pos = cycle_loss(moved, feats, codec, pos_beta=0.01)["pos"]
    assert pos.item() == pytest.approx((0.04 - 0.005) / 3, rel=1e-9)
    pos.backward()
    n = feats.shape[0] * feats.shape[1] * 3
    assert torch.allclose(moved.grad[..., 0], torch.full_like(moved.grad[..., 0], 1 / n))
    assert cycle_loss(moved, feats, codec, pos_beta=1.0)["pos"].item() == pytest.approx(0.04**2 / 6, rel=1e-9)


def test_kl_and_latent_terms():
    zeros = torch.zeros(4, 8)
    assert kl_to_standard_normal(LatentDistribution(zeros, zeros, zeros)) == 0
    assert kl_to_standard_normal(LatentDistribution(zeros + 1, zeros, zeros)) == 0.5
    a = LatentDistribution(zeros, zeros, zeros)
    b = LatentDistribution(zeros, zeros, zeros + 2)
    assert latent_l1(a, b) == 2


def test_a_motion_copied_onto_a_taller_body_penetrates_and_onto_a_shorter_floats():
    feats = _features(n=1)
    codec = feature_codec()
    poser = TargetBodies(pose_fn=SyntheticPoser())
    cfg = LossConfig(body_model="synthetic")
    tall = torch.tensor([[0.0, 2 / 3, 0.5, 0.5, 1.0, 0.5]])
    short = torch.tensor([[0.0, 2 / 3, 0.5, 0.5, 0.0, 0.5]])
    t = physics_terms(feats, codec, 20.0, cfg, poser, tall, None)
    s = physics_terms(feats, codec, 20.0, cfg, poser, short, None)
    assert t["penetrate"] > 0.05 and t["float"] == 0
    assert s["float"] > 0.05 and s["penetrate"] == 0
    assert all(math.isfinite(float(v)) for v in [*t.values(), *s.values()])


def test_bank_and_pose_fn_give_the_same_terms():
    feats = _features(n=2)
    vectors = torch.tensor([ADULT, [1.0, 0.7, 0.3, 0.8, 0.2, 0.4]], dtype=torch.float64)
    cfg = LossConfig(body_model="synthetic")
    via_fn = physics_terms(feats, feature_codec(), 20.0, cfg, TargetBodies.wrap(SyntheticPoser()),
                           vectors, None)
    via_bank = physics_terms(feats, feature_codec(), 20.0, cfg, TargetBodies.wrap(SyntheticBank(vectors)),
                             vectors, torch.tensor([0, 1]))
    for key in via_fn:
        assert torch.allclose(via_fn[key], via_bank[key])


def test_total_loss_weights_and_gradients():
    feats = _features(n=2).requires_grad_(True)
    zeros = torch.zeros(2, 8)
    latent = LatentDistribution(zeros, zeros, zeros)
    out = CycleOutput(motion_ab=feats, motion_aa=feats * 1.01, latent_a=latent, latent_ab=latent)
    ident = torch.tensor([ADULT, ADULT])
    bodies = TargetBodies(pose_fn=SyntheticPoser())
    off = LossConfig(physics=0.0, dyn=0.0)
    total, terms = total_loss(out, feats.detach(), feature_codec(), off, 20.0, None, ident, None)
    assert "physics" not in terms
    assert torch.allclose(total, terms["cycle"] + 1e-5 * terms["kl"] + 1e-2 * terms["latent"])
    on = LossConfig(body_model="synthetic")
    total, terms = total_loss(out, feats.detach(), feature_codec(), on, 20.0, bodies, ident, None)
    assert torch.allclose(total, terms["cycle"] + terms["physics"] + 1e-4 * terms["dyn"]
                          + 1e-5 * terms["kl"] + 1e-2 * terms["latent"])
    total.backward()
    assert torch.isfinite(feats.grad).all() and feats.grad.abs().sum() > 0


def test_foot_contact_heights_are_the_rest_heights_above_the_sole(adult_male_body_low):
    body = adult_male_body_low
    bank = TargetBodies.wrap(BatchPoser([body]))
    got = bank.foot_contact_heights(bank.bank_vectors.float(), torch.tensor([0, 0]), 0.015)
    assert got.shape == (2, 4)
    assert torch.allclose(got[0], body.foot_contact_heights(0.015).float(), atol=1e-5)
    # The anny ankle joint stands ~8 cm above the sole: an absolute 1.5 cm threshold never fires.
    assert (got[:, :2] > 0.06).all()


def test_slide_fires_on_a_grounded_walk_and_is_per_frame():
    feats = _features(n=1, frames=20)
    cfg = LossConfig(body_model="synthetic")
    poser = TargetBodies(pose_fn=SyntheticPoser())
    root, rotations = feature_codec().to_pose(feats)
    vectors = torch.tensor([ADULT])
    vertices, _, _ = poser.pose(vectors, None, root, rotations)
    lift = vertices[..., 2].amin(-1, keepdim=True)  # ground every frame: feet at rest height
    grounded = feats.clone()
    grounded[..., 2] -= lift[0, :, 0]
    terms = physics_terms(grounded, feature_codec(), 20.0, cfg, poser, vectors, None)
    assert terms["slide"] > 0
    _, joints, _ = poser.pose(vectors, None, *feature_codec().to_pose(grounded))
    contact = poser.foot_contact_heights(vectors, None, 0.015)[:, None, :]
    assert torch.isclose(terms["slide"], slide(joints, 20.0, contact_height=contact) / 20.0)


def test_content_term_is_the_rotation_distance_of_the_retargeted_motion():
    """loss.content compares M̂_A→B's joint rotations with M_A's (not the root position, which
    differs between bodies): a shifted root costs nothing, a turned joint its angle."""
    feats = _features(n=2)
    zeros = torch.zeros(2, 8)
    latent = LatentDistribution(zeros, zeros, zeros)
    codec = feature_codec()
    cfg = LossConfig(physics=0.0, dyn=0.0, content=2.0)
    ident = torch.tensor([ADULT, ADULT])
    shifted = feats.clone()
    shifted[..., :3] += 0.3
    _, terms = total_loss(CycleOutput(shifted, feats, latent, latent), feats, codec, cfg, 20.0, None, ident, None)
    assert terms["content"].abs() < 1e-3
    other = feats.clone()
    other[..., 3:] += 0.2 * torch.randn(other[..., 3:].shape, generator=torch.Generator().manual_seed(0))
    turned = cycle_loss(other, feats, codec)["rot"]
    total, terms = total_loss(CycleOutput(other, feats, latent, latent), feats, codec, cfg, 20.0, None, ident, None)
    assert turned > 0.05 and torch.isclose(terms["content"], turned)
    assert torch.isclose(total, terms["cycle"] + 1e-5 * terms["kl"] + 1e-2 * terms["latent"] + 2.0 * turned)


def test_reconstruction_term_is_the_cycle_loss_of_the_auto_encoding():
    feats = _features(n=2)
    zeros = torch.zeros(2, 8)
    latent = LatentDistribution(zeros, zeros, zeros)
    rec = feats * 1.05
    out = CycleOutput(motion_ab=feats, motion_aa=feats, latent_a=latent, latent_ab=latent, motion_rec=rec)
    ident = torch.tensor([ADULT, ADULT])
    cfg = LossConfig(physics=0.0, dyn=0.0, recon=0.5)
    total, terms = total_loss(out, feats, feature_codec(), cfg, 20.0, None, ident, None)
    expected = cycle_loss(rec, feats, feature_codec())["cycle"]
    assert expected > 0 and torch.isclose(terms["recon"], expected)
    assert torch.isclose(total, terms["cycle"] + 1e-5 * terms["kl"] + 1e-2 * terms["latent"] + 0.5 * expected)
    with pytest.raises(ValueError, match="reconstruct"):
        total_loss(CycleOutput(feats, feats, latent, latent), feats, feature_codec(), cfg, 20.0, None, ident, None)
