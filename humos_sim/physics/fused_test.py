"""Fused Triton lowest height / CoP (physics/fused.py) against the torch code.

The parity checks (eager, and torch.compile through the fused operators) run on CUDA in
this process and, on CPU, through Triton's interpreter in a subprocess: ``TRITON_INTERPRET=1``
must be set before the kernels are decorated (``triton.jit`` reads it then), which a pytest
process that may already hold compiled kernels cannot redo. Without triton installed (CI) they are skipped.

Tolerances (float32): lowest height and support mask exact (the same min, the same torch
support test); CoP atol 1e-6 m + rtol 1e-5 (sums of up to 1 500 weights in another order);
gradients atol 1e-6 + rtol 1e-4, under O(1) random upstream gradients.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from humos_sim.constants import LEARNING_FPS
from humos_sim.physics.cop import center_of_pressure
from humos_sim.physics.fused import lowest_and_cop, triton_available, use_fused
from humos_sim.physics.losses import lowest_height, physics_losses
from humos_sim.skeleton import NUM_JOINTS

needs_triton = pytest.mark.skipif(not triton_available(), reason="triton is not installed")
COP_TOL = {"atol": 1e-6, "rtol": 1e-5}
GRAD_TOL = {"atol": 1e-6, "rtol": 1e-4}
# (leading dims, vertices): several leading dims; one block and several blocks of BLOCK_V.
SHAPES = (((2, 3, 5), 1500), ((7,), 37), ((2, 4), 1024))
REPO = Path(__file__).resolve().parents[2]


def random_vertices(lead: tuple[int, ...], count: int, device: str, seed: int) -> torch.Tensor:
    """Body-sized random vertices [*lead, V, 3] reaching 2 cm below the ground, with the
    first frame lifted out of support, the second grounded at exactly z = 0 and the third
    holding one vertex at z = 0 (the kink of the pressure weight)."""
    gen = torch.Generator().manual_seed(seed)
    verts = torch.rand(*lead, count, 3, generator=gen) * torch.tensor([0.5, 0.4, 1.8])
    verts[..., 2] -= 0.02
    flat = verts.view(-1, count, 3)
    flat[0, :, 2] += 0.5
    flat[1, :, 2] -= flat[1, :, 2].min()
    if flat.shape[0] > 2:
        flat[2, count // 2, 2] = 0.0
    return verts.to(device).requires_grad_()


def check_parity(device: str) -> None:
    """Fused vs torch: values and gradients of lowest_and_cop, center_of_pressure and
    physics_losses on every SHAPES case (raises AssertionError on a mismatch)."""
    for seed, (lead, count) in enumerate(SHAPES):
        verts = random_vertices(lead, count, device, seed)
        lowest, cop, supported = lowest_and_cop(verts)
        ref_lowest = lowest_height(verts)
        ref_cop, ref_supported = center_of_pressure(verts, fused=False)
        assert torch.equal(lowest, ref_lowest), (lead, count)
        assert torch.equal(supported, ref_supported), (lead, count)
        assert not supported.view(-1)[0] and supported.view(-1)[1], (lead, count)
        torch.testing.assert_close(cop, ref_cop, **COP_TOL)
        gen = torch.Generator().manual_seed(100 + seed)
        g_low = torch.randn(lowest.shape, generator=gen).to(device)
        g_cop = torch.randn(cop.shape, generator=gen).to(device)
        grads = [
            torch.autograd.grad((low * g_low).sum() + (c * g_cop).sum(), verts, retain_graph=True)
            for low, c in ((lowest, cop), (ref_lowest, ref_cop))
        ]
        torch.testing.assert_close(grads[0][0], grads[1][0], **GRAD_TOL)
        only_cop = [torch.autograd.grad(c.sum(), verts)[0] for c in (cop, ref_cop)]
        torch.testing.assert_close(only_cop[0], only_cop[1], **GRAD_TOL)
        fused_cop = center_of_pressure(verts, fused=True)
        assert torch.equal(fused_cop[0], cop) and torch.equal(fused_cop[1], supported)

    assert_losses_match(functools.partial(physics_losses, fused=True), device)


def check_compiled(device: str) -> None:
    """torch.compile (fullgraph) of physics_losses through the fused operators equals eager
    torch in values and gradients."""
    compiled = torch.compile(functools.partial(physics_losses, fused=True), fullgraph=True)
    # Inductor's threaded reductions reorder float32 sums run to run: 1.1e-7 seen on a
    # gradient element of 2.7e-5, so the compiled check allows 1e-6 (GRAD_TOL's atol).
    assert_losses_match(compiled, device, grad_atol=GRAD_TOL["atol"])


def assert_losses_match(losses, device: str, grad_atol: float = 1e-7) -> None:
    """``losses`` (a physics_losses variant) equals eager torch physics_losses in values and
    in the gradients of their sum (to ``grad_atol`` + rtol 1e-4), with the vertices as both
    mesh and ZMP mass points."""
    verts = random_vertices((2, 12), 300, device, seed=7)
    joints = torch.rand(2, 12, NUM_JOINTS, 3).to(device).requires_grad_()
    masses = torch.rand(300).to(device)
    outs, grads = [], []
    for variant in (losses, functools.partial(physics_losses, fused=False)):
        out = variant(verts, joints, LEARNING_FPS, points=verts, masses=masses)
        outs.append(out)
        grads.append(torch.autograd.grad(sum(out.values()), (verts, joints)))
    for key in outs[1]:
        torch.testing.assert_close(outs[0][key], outs[1][key], atol=1e-6, rtol=1e-5)
    for fused_grad, ref_grad in zip(*grads, strict=True):
        torch.testing.assert_close(fused_grad, ref_grad, atol=grad_atol, rtol=1e-4)


def test_auto_dispatch_keeps_torch_off_cuda():
    verts = torch.zeros(2, 4, 3)
    assert not use_fused(verts)
    assert not use_fused(verts.double())
    assert use_fused(verts, fused=True) and not use_fused(verts, fused=False)


def test_rejects_float64():
    with pytest.raises(TypeError, match="float32"):
        lowest_and_cop(torch.zeros(2, 4, 3, dtype=torch.float64))


@needs_triton
def test_interpreter_matches_torch():
    env = {**os.environ, "TRITON_INTERPRET": "1"}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, (str(REPO), env.get("PYTHONPATH"))))
    code = ("from humos_sim.physics.fused_test import check_compiled, check_parity; "
            "check_parity('cpu'); check_compiled('cpu')")
    run = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600
    )
    assert run.returncode == 0, run.stdout + run.stderr


@needs_triton
@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_torch():
    check_parity("cuda")
    check_compiled("cuda")
