"""Triton kernels of :mod:`humos_sim.physics.fused` (imported only when the fused path runs).

Both kernels take the vertices as ``[R, V, 3]`` float32, contiguous, one program per row
(frame), looping over the row's vertices in blocks of ``BLOCK_V``. Per vertex i of a row,
with h_i = z_i and the HUMOS pressure weight of :func:`humos_sim.physics.pressure.pressure_weights`

    w(h) = exp(-COP_W h+) + COP_K h-,      h+ = max(h, 0), h- = max(-h, 0),

the forward kernel reads each vertex once and writes, per row, the lowest height, the
index of the (first) lowest vertex, and the moments (W, Mx, My) = sum_i w_i (1, x_i, y_i).
The backward kernel reads each vertex once more and writes its gradient once, from the
gradients (gL, gW, gMx, gMy) of those outputs::

    d/dx_i = gMx w_i,   d/dy_i = gMy w_i,
    d/dz_i = w'(h_i) (gW + gMx x_i + gMy y_i) + gL [i == argmin],

with w'(h) = -COP_W exp(-COP_W h) [h >= 0] - COP_K [h <= 0]: torch's clamp passes the
gradient where its input equals the bound, so at h = 0 exactly both branches count
(-COP_W - COP_K), which is what autograd gives the reference torch code.
"""

from __future__ import annotations

import triton
import triton.language as tl


@triton.jit
def ground_moments_fwd(
    verts_ptr,
    lowest_ptr,
    argmin_ptr,
    moments_ptr,
    V,
    COP_W: tl.constexpr,
    COP_K: tl.constexpr,
    BLOCK_V: tl.constexpr,
):
    row = tl.program_id(0).to(tl.int64)
    base = verts_ptr + row * V * 3
    lanes = tl.arange(0, BLOCK_V)
    best = tl.full([BLOCK_V], float("inf"), tl.float32)
    best_i = tl.zeros([BLOCK_V], tl.int32)
    total = tl.zeros([BLOCK_V], tl.float32)
    mom_x = tl.zeros([BLOCK_V], tl.float32)
    mom_y = tl.zeros([BLOCK_V], tl.float32)
    for start in range(0, V, BLOCK_V):
        idx = start + lanes
        mask = idx < V
        ptr = base + idx * 3
        x = tl.load(ptr, mask=mask, other=0.0)
        y = tl.load(ptr + 1, mask=mask, other=0.0)
        # Masked lanes get z = +inf: never the lowest, and weight exp(-inf) + 0 = 0.
        z = tl.load(ptr + 2, mask=mask, other=float("inf"))
        lower = z < best  # strict: the first of equal heights in a lane stays
        best = tl.where(lower, z, best)
        best_i = tl.where(lower, idx, best_i)
        w = tl.exp(-COP_W * tl.maximum(z, 0.0)) + COP_K * tl.maximum(-z, 0.0)
        total += w
        mom_x += w * x
        mom_y += w * y
    lowest = tl.min(best, axis=0)
    first = tl.min(tl.where(best == lowest, best_i, V), axis=0)  # first of exact ties
    tl.store(lowest_ptr + row, lowest)
    tl.store(argmin_ptr + row, first)
    tl.store(moments_ptr + row * 3, tl.sum(total, axis=0))
    tl.store(moments_ptr + row * 3 + 1, tl.sum(mom_x, axis=0))
    tl.store(moments_ptr + row * 3 + 2, tl.sum(mom_y, axis=0))


@triton.jit
def ground_moments_bwd(
    verts_ptr,
    argmin_ptr,
    grad_lowest_ptr,
    grad_moments_ptr,
    grad_verts_ptr,
    V,
    COP_W: tl.constexpr,
    COP_K: tl.constexpr,
    BLOCK_V: tl.constexpr,
):
    row = tl.program_id(0).to(tl.int64)
    base = row * V * 3
    g_low = tl.load(grad_lowest_ptr + row)
    g_w = tl.load(grad_moments_ptr + row * 3)
    g_x = tl.load(grad_moments_ptr + row * 3 + 1)
    g_y = tl.load(grad_moments_ptr + row * 3 + 2)
    first = tl.load(argmin_ptr + row)
    lanes = tl.arange(0, BLOCK_V)
    for start in range(0, V, BLOCK_V):
        idx = start + lanes
        mask = idx < V
        off = base + idx * 3
        x = tl.load(verts_ptr + off, mask=mask, other=0.0)
        y = tl.load(verts_ptr + off + 1, mask=mask, other=0.0)
        z = tl.load(verts_ptr + off + 2, mask=mask, other=0.0)
        decay = tl.exp(-COP_W * tl.maximum(z, 0.0))
        w = decay + COP_K * tl.maximum(-z, 0.0)
        dw = tl.where(z >= 0.0, -COP_W * decay, 0.0) + tl.where(z <= 0.0, -COP_K, 0.0)
        gz = dw * (g_w + g_x * x + g_y * y) + tl.where(idx == first, g_low, 0.0)
        tl.store(grad_verts_ptr + off, g_x * w, mask=mask)
        tl.store(grad_verts_ptr + off + 1, g_y * w, mask=mask)
        tl.store(grad_verts_ptr + off + 2, gz, mask=mask)

