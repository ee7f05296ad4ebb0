"""Fused per-frame ground terms of a mesh: lowest height and HUMOS CoP in one pass (Triton).

:func:`lowest_and_cop` returns what the torch code of :mod:`humos_sim.physics.losses` and
:mod:`humos_sim.physics.cop` computes from the vertices ``[..., T, V, 3]``:

- ``lowest = vertices[..., 2].amin(-1)`` (:func:`humos_sim.physics.losses.lowest_height`),
- ``supported = support_mask(lowest)``,
- ``cop = weighted_ground_mean(vertices, pressure_weights(vertices[..., 2]), supported)``
  (unsupported frames divide by 1),

but reads the vertex tensor once in the forward pass (one Triton kernel: min z with its
index, W = sum w, sum w x, sum w y per frame) and once in the backward pass (one kernel
that writes the vertex gradient once), instead of the several passes and ``[..., T, V]``
intermediates of eager torch or inductor. The support mask and the division by W are
the reference torch functions (``support_mask``, ``divide_supported``) applied to the
per-frame results (``[..., T]``-sized).

Differences from the torch code (both measure-zero for real meshes):

- torch's ``amin`` splits the gradient of the lowest height evenly among exactly tied
  lowest vertices; here it all goes to the first of them.
- The per-frame sums are taken in another order: results agree to float32 rounding.

The kernels are registered as torch operators (``humos_sim::ground_moments`` and its
backward), so ``torch.compile`` of code that calls them compiles everything around them.
Float32 only. The kernels live in :mod:`humos_sim.physics._fused_kernels`, imported (with
triton) on the first fused call, so importing this module needs no triton. Setting
``TRITON_INTERPRET=1`` before that first call runs the kernels on CPU tensors with
Triton's interpreter (what the CPU tests do).
"""

from __future__ import annotations

import importlib.util
from functools import cache

import torch

from humos_sim.physics.pressure import COP_K, COP_W, divide_supported, support_mask

# Launch configuration: vertices per block of the per-row loop (a power of two, as Triton
# blocks must be) and warps per program. Ours, the fastest of a sweep on an H100 (triton 3.6,
# 12 000 frames of 13 718 and of 1 229 vertices): forward 640 us = 3.1 TB/s, as fast as a
# device copy, for every block of 256-2048 vertices; backward 1.45 ms = 2.7 TB/s (read +
# write) with 16 warps, against 3.0 ms with 4 (more stores in flight).
FWD_BLOCK_V, FWD_WARPS = 512, 4
BWD_BLOCK_V, BWD_WARPS = 512, 16


@cache
def triton_available() -> bool:
    """Whether triton can be imported (checked without importing it)."""
    return importlib.util.find_spec("triton") is not None


def use_fused(vertices: torch.Tensor, fused: bool | None = None) -> bool:
    """Whether to take the fused path: ``fused`` if given, else automatically when the
    vertices are float32 on CUDA and triton is installed (also under torch.compile, which
    compiles the code around the kernels)."""
    if fused is not None:
        return fused
    return vertices.is_cuda and vertices.dtype == torch.float32 and triton_available()


# The two kernels as torch operators (torch.library.custom_op): opaque to torch.compile,
# which traces them through their fake (shape-only) versions and compiles the code around them.
# Explicit schemas: inferring them from postponed (string) annotations differs across torch versions.
@torch.library.custom_op("humos_sim::ground_moments", mutates_args=(),
                         schema="(Tensor vertices) -> (Tensor, Tensor, Tensor)")
def ground_moments(vertices: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``[R, V, 3]`` float32 vertices -> ``(lowest [R], argmin [R] int32, moments [R, 3])``,
    moments = ``(sum w, sum w x, sum w y)`` of the HUMOS pressure weights w(z) (pressure.py)."""
    from humos_sim.physics import _fused_kernels as kernels  # noqa: PLC0415 (needs triton)

    rows, count, _ = vertices.shape
    lowest = vertices.new_empty(rows)
    argmin = torch.empty(rows, dtype=torch.int32, device=vertices.device)
    moments = vertices.new_empty(rows, 3)
    kernels.ground_moments_fwd[(rows,)](
        vertices, lowest, argmin, moments, count,
        COP_W=COP_W, COP_K=COP_K, BLOCK_V=FWD_BLOCK_V, num_warps=FWD_WARPS,
    )  # fmt: skip
    return lowest, argmin, moments


@ground_moments.register_fake
def _ground_moments_fake(vertices):
    rows = vertices.shape[0]
    return (vertices.new_empty(rows), vertices.new_empty(rows, dtype=torch.int32),
            vertices.new_empty(rows, 3))  # fmt: skip


@torch.library.custom_op("humos_sim::ground_moments_backward", mutates_args=(),
                         schema="(Tensor vertices, Tensor argmin, Tensor grad_lowest, Tensor grad_moments) -> Tensor")
def ground_moments_backward(
    vertices: torch.Tensor, argmin: torch.Tensor, grad_lowest: torch.Tensor, grad_moments: torch.Tensor
) -> torch.Tensor:
    """The vertex gradient of :func:`ground_moments` from its outputs' gradients."""
    from humos_sim.physics import _fused_kernels as kernels  # noqa: PLC0415 (needs triton)

    rows, count, _ = vertices.shape
    grad = torch.empty_like(vertices)
    kernels.ground_moments_bwd[(rows,)](
        vertices, argmin, grad_lowest.contiguous(), grad_moments.contiguous(), grad, count,
        COP_W=COP_W, COP_K=COP_K, BLOCK_V=BWD_BLOCK_V, num_warps=BWD_WARPS,
    )  # fmt: skip
    return grad


@ground_moments_backward.register_fake
def _ground_moments_backward_fake(vertices, argmin, grad_lowest, grad_moments):
    return torch.empty_like(vertices)


def _setup_context(ctx, inputs, output) -> None:
    ctx.save_for_backward(inputs[0], output[1])


def _backward(ctx, grad_lowest, grad_argmin, grad_moments):
    vertices, argmin = ctx.saved_tensors
    # An output whose gradient autograd did not need arrives as None: it contributes nothing.
    rows = vertices.shape[0]
    grad_lowest = vertices.new_zeros(rows) if grad_lowest is None else grad_lowest
    grad_moments = vertices.new_zeros(rows, 3) if grad_moments is None else grad_moments
    return ground_moments_backward(vertices, argmin, grad_lowest, grad_moments)


ground_moments.register_autograd(_backward, setup_context=_setup_context)


def lowest_and_cop(vertices: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Lowest height, CoP and support mask of each frame, fused (see the module docstring).

    Args:
        vertices: ``[..., T, V, 3]`` float32 mesh vertices in m (Z up, ground z = 0), on
            CUDA (or on CPU under ``TRITON_INTERPRET=1``).

    Returns:
        ``(lowest [..., T], cop [..., T, 2], supported [..., T] bool)``.
    """
    if vertices.dtype != torch.float32:
        raise TypeError(f"the fused path is float32 only, got {vertices.dtype}")
    if vertices.shape[-1] != 3 or vertices.shape[-2] == 0:
        raise ValueError(f"vertices must be [..., T, V>0, 3], got {tuple(vertices.shape)}")
    frames = vertices.shape[:-2]
    lowest, _, moments = ground_moments(vertices.reshape(-1, *vertices.shape[-2:]).contiguous())
    supported = support_mask(lowest)
    cop = divide_supported(moments[:, 1:], moments[:, 0], supported)
    return lowest.reshape(frames), cop.reshape(*frames, 2), supported.reshape(frames)
