"""HUMOS centre-of-pressure estimate and support mask."""

from __future__ import annotations

import math

import pytest
import torch

from humos_sim.physics.cop import center_of_pressure
from humos_sim.physics.pressure import COP_K, COP_SUPPORT_MIN, COP_W, SUPPORT_HEIGHT, pressure_weights


def test_weights_follow_both_branches():
    h = torch.tensor([-0.02, -0.001, 0.0, 0.01, 0.1, 0.3], dtype=torch.float64)
    expected = torch.where(h < 0, 1 - COP_K * h, torch.exp(-COP_W * h))
    assert torch.allclose(pressure_weights(h), expected, rtol=0, atol=1e-15)


def test_weights_stay_finite_far_below_and_above_ground():
    h = torch.tensor([-50.0, 50.0], requires_grad=True)
    w = pressure_weights(h)
    w.sum().backward()
    assert torch.isfinite(w).all() and torch.isfinite(h.grad).all()


def test_support_height_is_about_25cm():
    assert math.isclose(SUPPORT_HEIGHT, 0.2534, abs_tol=1e-4)
    assert math.isclose(math.exp(-COP_W * SUPPORT_HEIGHT), COP_SUPPORT_MIN)


def test_two_feet_on_the_ground_put_cop_between_them():
    left = torch.tensor([[0.1, 0.0, 0.0], [0.1, 0.2, 0.0]])
    right = torch.tensor([[-0.1, 0.0, 0.0], [-0.1, 0.2, 0.0]])
    head = torch.tensor([[0.5, 0.5, 1.7]])  # far above: weight ~ 0
    verts = torch.cat((left, right, head))[None]
    cop, supported = center_of_pressure(verts)
    assert supported.tolist() == [True]
    assert torch.allclose(cop[0], torch.tensor([0.0, 0.1]), atol=1e-6)


def test_penetrating_vertex_pulls_cop_linearly():
    verts = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, -0.01]]], dtype=torch.float64)
    cop, _ = center_of_pressure(verts)
    w_below = 1 + COP_K * 0.01
    assert torch.allclose(cop[0, 0], torch.tensor(w_below / (1 + w_below), dtype=torch.float64))


def test_no_support_above_25cm():
    base = torch.tensor([[0.0, 0.0, 0.0], [0.3, 0.1, 0.5]], dtype=torch.float64)
    lifted = torch.stack([base + torch.tensor([0, 0, dz]) for dz in (0.20, 0.25, 0.26, 3.0, 40.0)])
    cop, supported = center_of_pressure(lifted)
    assert supported.tolist() == [True, True, False, False, False]
    assert torch.isfinite(cop).all()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_batched_shapes(dtype):
    verts = torch.rand(2, 3, 5, 7, 3, dtype=dtype) * 0.3
    cop, supported = center_of_pressure(verts)
    assert cop.shape == (2, 3, 5, 2) and cop.dtype == dtype
    assert supported.shape == (2, 3, 5) and supported.dtype == torch.bool
    one, _ = center_of_pressure(verts[1, 2])
    assert torch.allclose(cop[1, 2], one)


def test_gradcheck():
    gen = torch.Generator().manual_seed(0)
    verts = torch.rand(3, 6, 3, generator=gen, dtype=torch.float64) * 0.2
    verts[..., 2] -= 0.05  # some vertices below ground, some above
    verts.requires_grad_()
    assert torch.autograd.gradcheck(lambda v: center_of_pressure(v)[0], (verts,))


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    verts = torch.rand(4, 9, 3) * 0.3
    cop, supported = center_of_pressure(verts)
    cop_gpu, supported_gpu = center_of_pressure(verts.cuda())
    assert torch.allclose(cop_gpu.cpu(), cop, atol=1e-6)
    assert torch.equal(supported_gpu.cpu(), supported)
