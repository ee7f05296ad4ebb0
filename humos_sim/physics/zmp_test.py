"""Physics identities of the ZMP, on synthetic point clouds."""

from __future__ import annotations

import math

import pytest
import torch

from humos_sim.constants import GRAVITY
from humos_sim.physics.zmp import center_of_mass, central_acceleration, zmp

FPS = 20.0
T = 9


def box_points(dtype=torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
    """A 4x3x5 grid of points (a box 0.4 x 0.3 x 1.6 m) with unequal positive masses."""
    xs = torch.linspace(-0.2, 0.2, 4, dtype=dtype)
    ys = torch.linspace(-0.15, 0.15, 3, dtype=dtype)
    zs = torch.linspace(0.0, 1.6, 5, dtype=dtype)
    grid = torch.stack(torch.meshgrid(xs, ys, zs, indexing="ij"), dim=-1).reshape(-1, 3)
    masses = 1.0 + torch.arange(grid.shape[0], dtype=dtype) % 7
    return grid, masses


def times(dtype=torch.float64) -> torch.Tensor:
    return torch.arange(T, dtype=dtype) / FPS


def translated(points: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """Rigidly translate ``points [N,3]`` by ``offsets [T,3]`` -> ``[T,N,3]``."""
    return points[None] + offsets[:, None, :]


def test_static_pose_gives_com_projection():
    points, masses = box_points()
    motion = translated(points, torch.zeros(T, 3, dtype=points.dtype) + 0.3)
    result = zmp(motion, masses, FPS)
    com = center_of_mass(motion, masses)[1:-1, :2]
    assert result.zmp.shape == (T - 2, 2)
    assert result.valid.all()
    assert (result.zmp - com).abs().max() < 1e-6


def test_constant_horizontal_acceleration():
    points, masses = box_points()
    a = torch.tensor([1.5, -0.7], dtype=points.dtype)
    t = times()
    offsets = torch.zeros(T, 3, dtype=points.dtype)
    offsets[:, :2] = 0.5 * a * t[:, None] ** 2
    motion = translated(points, offsets)
    com = center_of_mass(motion, masses)[1:-1]
    h = com[:, 2:3]
    expected = com[:, :2] - h * a / GRAVITY
    assert (zmp(motion, masses, FPS).zmp - expected).abs().max() < 1e-6


def test_vertical_acceleration_enters_as_g_plus_zddot():
    points, masses = box_points()
    a = torch.tensor([1.0, 0.5, 3.0], dtype=points.dtype)
    offsets = 0.5 * a * times()[:, None] ** 2
    motion = translated(points, offsets)
    com = center_of_mass(motion, masses)[1:-1]
    expected = com[:, :2] - com[:, 2:3] * a[:2] / (GRAVITY + a[2])
    assert (zmp(motion, masses, FPS).zmp - expected).abs().max() < 1e-6


def spinning(points: torch.Tensor, omega: float, center: torch.Tensor) -> torch.Tensor:
    """Rotate ``points`` about the vertical axis through ``center`` at ``omega`` rad/s."""
    angle = omega * times(points.dtype)
    c, s = torch.cos(angle), torch.sin(angle)
    rel = points - center
    x = c[:, None] * rel[None, :, 0] - s[:, None] * rel[None, :, 1]
    y = s[:, None] * rel[None, :, 0] + c[:, None] * rel[None, :, 1]
    z = rel[None, :, 2].expand(T, -1)
    return torch.stack((x, y, z), dim=-1) + center


def test_spin_about_vertical_axis_through_com():
    # Asymmetric in the horizontal plane, mirror-symmetric in z about the CoM, so the
    # products of inertia I_xz, I_yz vanish and a vertical spin needs no horizontal torque.
    gen = torch.Generator().manual_seed(0)
    layer = torch.rand(12, 2, generator=gen, dtype=torch.float64) * torch.tensor([0.5, 0.2])
    layer_masses = 0.5 + torch.rand(12, generator=gen, dtype=torch.float64)
    top = torch.cat((layer, torch.full((12, 1), 1.3, dtype=torch.float64)), dim=1)
    bottom = torch.cat((layer, torch.full((12, 1), 0.5, dtype=torch.float64)), dim=1)
    points = torch.cat((top, bottom))
    masses = torch.cat((layer_masses, layer_masses))
    com0 = center_of_mass(points[None], masses)[0]
    motion = spinning(points, omega=6.0, center=com0)
    result = zmp(motion, masses, FPS)
    assert (result.zmp - com0[:2]).abs().max() < 1e-6


def test_humos_variant_differs_exactly_as_predicted():
    points, masses = box_points()
    a = torch.tensor([1.2, -0.4, 2.5], dtype=points.dtype)
    motion = translated(points, 0.5 * a * times()[:, None] ** 2)
    # Add a spin so the angular-momentum term takes part too.
    motion = spinning(motion[0], 3.0, center_of_mass(motion[:1], masses)[0]) + (
        motion - motion[:1]
    )
    standard = zmp(motion, masses, FPS, variant="standard").zmp
    humos = zmp(motion, masses, FPS, variant="humos").zmp
    com_all = center_of_mass(motion, masses)
    com = com_all[1:-1]
    zdd = central_acceleration(com_all, FPS, dim=-2)[:, 2:3]
    assert (zdd - a[2]).abs().max() < 1e-9
    # (Z - P) * denominator is the same numerator in both variants.
    lhs = (humos - com[:, :2]) * (GRAVITY - zdd)
    rhs = (standard - com[:, :2]) * (GRAVITY + zdd)
    assert (lhs - rhs).abs().max() < 1e-9
    ratio = (GRAVITY + a[2]) / (GRAVITY - a[2])
    assert ((humos - com[:, :2]) - ratio * (standard - com[:, :2])).abs().max() < 1e-9
    assert (humos - standard).abs().max() > 1e-3


def test_free_fall_is_flagged_not_divided():
    points, masses = box_points()
    offsets = torch.zeros(T, 3, dtype=points.dtype)
    offsets[:, 2] = 2.0 - 0.5 * GRAVITY * times() ** 2
    offsets[:, 0] = 0.1 * times()
    result = zmp(translated(points, offsets), masses, FPS)
    assert not result.valid.any()
    assert torch.isfinite(result.zmp).all()


def test_humos_singular_frame_is_flagged():
    points, masses = box_points()
    offsets = torch.zeros(T, 3, dtype=points.dtype)
    offsets[:, 2] = 0.5 * GRAVITY * times() ** 2  # z'' = +g: humos denominator g - z'' = 0
    motion = translated(points, offsets)
    assert zmp(motion, masses, FPS).valid.all()
    humos = zmp(motion, masses, FPS, variant="humos")
    assert not humos.valid.any()
    assert torch.isfinite(humos.zmp).all()


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_batched_matches_per_clip(dtype):
    gen = torch.Generator().manual_seed(1)
    motion = torch.rand(2, 3, 7, 11, 3, generator=gen, dtype=torch.float64).to(dtype)
    masses = (0.5 + torch.rand(2, 3, 11, generator=gen, dtype=torch.float64)).to(dtype)
    batched = zmp(motion, masses, FPS)
    assert batched.zmp.dtype == dtype and batched.zmp.shape == (2, 3, 5, 2)
    for i in range(2):
        for j in range(3):
            one = zmp(motion[i, j], masses[i, j], FPS)
            tol = 1e-4 if dtype == torch.float32 else 1e-12
            assert torch.allclose(batched.zmp[i, j], one.zmp, atol=tol, rtol=tol)
            assert torch.equal(batched.valid[i, j], one.valid)
    shared = zmp(motion, masses[0, 0], FPS)
    alone = zmp(motion[1, 2], masses[0, 0], FPS).zmp
    assert torch.allclose(shared.zmp[1, 2], alone, atol=tol, rtol=tol)


def test_float32_far_from_origin_is_accurate():
    """A 10 s clip walking 12 m, 20 m from the origin: float32 arithmetic stays within
    0.1 mm of float64 on the same (float32-rounded) inputs."""
    gen = torch.Generator().manual_seed(2)
    size = torch.tensor([0.4, 0.3, 1.7], dtype=torch.float64)
    points = torch.rand(500, 3, generator=gen, dtype=torch.float64) * size
    masses = 0.1 + torch.rand(500, generator=gen, dtype=torch.float64)
    t = torch.arange(200, dtype=torch.float64) / FPS
    walk = (20.0 + 1.2 * t, 15.0 + 0.05 * torch.sin(9 * t), 0.02 * torch.sin(11 * t))
    sway = 0.01 * torch.sin(7 * t[:, None, None] + points[None])
    motion = points[None] + torch.stack(walk, -1)[:, None, :] + sway
    motion32, masses32 = motion.float(), masses.float()
    ref = zmp(motion32.double(), masses32.double(), FPS).zmp
    low = zmp(motion32, masses32, FPS).zmp
    assert (low.double() - ref).abs().max() < 1e-4


def test_gradcheck():
    gen = torch.Generator().manual_seed(3)
    points = torch.rand(5, 4, 3, generator=gen, dtype=torch.float64).requires_grad_()
    masses = (0.5 + torch.rand(4, generator=gen, dtype=torch.float64)).requires_grad_()
    for variant in ("standard", "humos"):
        assert torch.autograd.gradcheck(
            lambda p, m, v=variant: zmp(p, m, FPS, variant=v).zmp, (points, masses)
        )
    assert torch.autograd.gradcheck(center_of_mass, (points, masses))


def test_rejects_bad_input():
    points, masses = box_points()
    with pytest.raises(ValueError, match="variant"):
        zmp(points.expand(4, -1, -1), masses, FPS, variant="upside-down")
    with pytest.raises(ValueError, match="3 frames"):
        zmp(points.expand(2, -1, -1), masses, FPS)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    points, masses = box_points(torch.float32)
    a = torch.tensor([1.0, 0.5, 3.0])
    motion = translated(points, 0.5 * a * times(torch.float32)[:, None] ** 2)
    cpu = zmp(motion, masses, FPS).zmp
    gpu = zmp(motion.cuda(), masses.cuda(), FPS).zmp
    assert torch.allclose(gpu.cpu(), cpu, atol=1e-5)
    assert not math.isnan(gpu.sum().item())
