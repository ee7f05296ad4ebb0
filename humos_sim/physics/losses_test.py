"""The four HUMOS losses: values on constructed cases and gradients."""

from __future__ import annotations

import pytest
import torch

from humos_sim.physics.cop import center_of_pressure
from humos_sim.physics.losses import (
    FOOT_CONTACT_HEIGHT,
    GM_SCALE,
    dynamic_stability,
    float_loss,
    geman_mcclure,
    penetrate,
    physics_losses,
    slide,
)
from humos_sim.physics.pressure import SUPPORT_HEIGHT
from humos_sim.physics.zmp import zmp
from humos_sim.skeleton import FOOT_JOINTS, NUM_JOINTS

FPS = 20.0


def slab(heights: list[float], dtype=torch.float64) -> torch.Tensor:
    """Frames of a 0.3 m square slab of 9 vertices whose lowest point is at ``heights``."""
    xs = torch.linspace(0.0, 0.3, 3, dtype=dtype)
    grid = torch.stack(torch.meshgrid(xs, xs, indexing="ij"), -1).reshape(-1, 2)
    z = torch.linspace(0.0, 0.5, 9, dtype=dtype)
    base = torch.cat((grid, z[:, None]), dim=1)
    return torch.stack([base + torch.tensor([0.0, 0.0, h], dtype=dtype) for h in heights])


def test_penetrate_and_float_values():
    verts = slab([0.0, -0.03, 0.1, 0.02, 0.4])
    expected = torch.tensor([0, 0.03, 0, 0, 0.0], dtype=verts.dtype)
    assert torch.allclose(penetrate(verts, reduction="none"), expected)
    # The last frame is out of support range (lowest vertex > ~25 cm): no float pull.
    expected = torch.tensor([0, 0, 0.1, 0.02, 0.0], dtype=verts.dtype)
    assert torch.allclose(float_loss(verts, reduction="none"), expected)
    everywhere = float_loss(verts, max_height=None, reduction="none")
    assert torch.isclose(everywhere[-1], torch.tensor(0.4, dtype=verts.dtype))
    assert torch.isclose(penetrate(verts), torch.tensor(0.006, dtype=verts.dtype))
    assert SUPPORT_HEIGHT < 0.4


def foot_track(speed: float, height: float, frames: int = 6) -> torch.Tensor:
    """``[frames, 22, 3]`` joints: all at 1 m except the foot joints at ``height``,
    sliding along +x at ``speed`` m/s."""
    joints = torch.zeros(frames, NUM_JOINTS, 3, dtype=torch.float64)
    joints[..., 2] = 1.0
    t = torch.arange(frames, dtype=torch.float64) / FPS
    joints[:, list(FOOT_JOINTS), 0] = speed * t[:, None]
    joints[:, list(FOOT_JOINTS), 2] = height
    return joints


def test_slide_counts_feet_in_contact_only():
    half_metre = torch.tensor(0.5, dtype=torch.float64)
    assert torch.isclose(slide(foot_track(0.5, 0.01), FPS), half_metre, atol=1e-6)
    assert slide(foot_track(0.5, FOOT_CONTACT_HEIGHT + 0.01), FPS) == 0
    joints = foot_track(0.5, 0.01)
    joints[3, FOOT_JOINTS[0], 2] = 0.1  # lifted in frame 3: pairs (2,3) and (3,4) don't count
    per = slide(joints, FPS, reduction="none")
    assert per.shape == (5, len(FOOT_JOINTS))
    assert per[2, 0] == 0 and per[3, 0] == 0
    assert torch.isclose(per[1, 0], half_metre)


def test_geman_mcclure_is_bounded_and_half_at_scale():
    r2 = torch.tensor([0.0, GM_SCALE**2, 1e6])
    assert torch.allclose(geman_mcclure(r2), torch.tensor([0.0, 0.5, 1.0]), atol=1e-6)


def test_dynamic_stability_masks_inactive_frames():
    cop = torch.zeros(3, 2, dtype=torch.float64)
    z = torch.tensor([[GM_SCALE, 0.0], [0.0, 0.0], [5.0, 0.0]], dtype=torch.float64)
    active = torch.tensor([True, True, False])
    per = dynamic_stability(cop, z, active, reduction="none")
    assert torch.allclose(per, torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64))


def random_motion(frames=5, verts=6, dtype=torch.float64, seed=0):
    gen = torch.Generator().manual_seed(seed)
    size = torch.tensor([0.4, 0.3, 0.3], dtype=dtype)
    v = torch.rand(frames, verts, 3, generator=gen, dtype=dtype) * size
    v[..., 2] -= 0.05
    joints = torch.rand(frames, NUM_JOINTS, 3, generator=gen, dtype=dtype) * 0.3
    feet = torch.rand(frames, len(FOOT_JOINTS), generator=gen, dtype=dtype)
    joints[:, list(FOOT_JOINTS), 2] = 0.005 + 0.004 * feet
    masses = 0.5 + torch.rand(verts, generator=gen, dtype=dtype)
    return v, joints, masses


def test_gradcheck_losses():
    verts, joints, masses = random_motion()
    verts.requires_grad_()
    joints.requires_grad_()
    assert torch.autograd.gradcheck(lambda v: penetrate(v, reduction="none"), (verts,))
    assert torch.autograd.gradcheck(lambda v: float_loss(v, reduction="none"), (verts,))
    assert torch.autograd.gradcheck(lambda j: slide(j, FPS, reduction="none"), (joints,))

    def dyn(v):
        result = zmp(v, masses, FPS)
        cop, supported = center_of_pressure(v[1:-1])
        return dynamic_stability(cop, result.zmp, supported & result.valid, reduction="none")

    # A slowly moving body (mm per frame), so that the ZMP is valid and the term active.
    gen = torch.Generator().manual_seed(1)
    jitter = 0.002 * torch.rand(verts.shape, generator=gen, dtype=verts.dtype)
    smooth = (verts.detach()[:1] + jitter).requires_grad_()
    assert (dyn(smooth) > 0).all()  # the check below is not vacuous
    assert torch.autograd.gradcheck(dyn, (smooth,))


def test_physics_losses_match_the_separate_terms():
    verts, joints, masses = random_motion(frames=7, verts=10, dtype=torch.float32, seed=4)
    out = physics_losses(verts, joints, FPS, points=verts, masses=masses)
    assert set(out) == {"penetrate", "float", "slide", "dynamic_stability"}
    assert torch.isclose(out["penetrate"], penetrate(verts))
    assert torch.isclose(out["float"], float_loss(verts))
    assert torch.isclose(out["slide"], slide(joints, FPS))
    result = zmp(verts, masses, FPS)
    cop, supported = center_of_pressure(verts)
    dyn = dynamic_stability(cop[1:-1], result.zmp, supported[1:-1] & result.valid)
    assert torch.isclose(out["dynamic_stability"], dyn)


def test_physics_losses_batched_backward():
    verts, joints, masses = random_motion(frames=6, verts=8, dtype=torch.float32)
    verts = verts.expand(2, 3, -1, -1, -1).clone().requires_grad_()
    joints = joints.expand(2, 3, -1, -1, -1).clone().requires_grad_()
    out = physics_losses(verts, joints, FPS, points=verts, masses=masses)
    sum(out.values()).backward()
    assert torch.isfinite(verts.grad).all() and torch.isfinite(joints.grad).all()


def test_rejects_unknown_reduction():
    with pytest.raises(ValueError, match="reduction"):
        penetrate(slab([0.0]), reduction="sum")


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    verts, joints, masses = random_motion(frames=7, verts=10, dtype=torch.float32, seed=4)
    cpu = physics_losses(verts, joints, FPS, points=verts, masses=masses)
    gpu_verts = verts.cuda()
    gpu = physics_losses(gpu_verts, joints.cuda(), FPS, points=gpu_verts, masses=masses.cuda())
    for key, value in cpu.items():
        assert torch.allclose(gpu[key].cpu(), value, atol=1e-5), key
