"""The project's one mass model: the body volume split into the 22 SMPL segments.

Voxel centres on a regular grid are tested for being inside the closed mesh with warp's
winding-number query; each inside voxel belongs to the dominant skinning segment of its
closest surface point (barycentric blend of the face's vertex weights). Each segment's
mass, centre of mass and inertia tensor follow from its voxels (each voxel a uniform cube).
Two point-mass distributions derive from it: six mass points per segment that reproduce
its inertial exactly (docs/design.md), and vertex masses (each segment's mass spread over the
vertices it dominates, proportionally to their surface area), the HUMOS way.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from humos_sim.skeleton import NUM_JOINTS

BODY_DENSITY = 985.0  # kg/m^3, whole-body density used by IPMAN/HUMOS (Tripathi et al. 2023)
VOXEL_PITCH = 0.01  # m; docs/design.md: 1 cm gives part volumes within 0.01 % of the mesh volume
_WINDING_ACCURACY = 2.0  # warp's fast-winding-number accuracy parameter (its documented default)
_QUERY_BATCH = 2_000_000  # voxel centres per warp launch (bounds host memory)


@dataclasses.dataclass(frozen=True)
class SegmentInertials:
    """Per-segment rigid-body inertials in the rest frame (world axes)."""

    mass: np.ndarray  # (22,) kg
    com: np.ndarray  # (22, 3) m
    inertia: np.ndarray  # (22, 3, 3) kg m^2, about the segment CoM
    volume: np.ndarray  # (22,) m^3


def _inside_and_segment(vertices, faces, skin_weights, points):
    """Winding-number inside test and dominant segment of the closest surface point."""
    import warp as wp  # noqa: PLC0415  (heavy; imported on first use)

    wp.config.quiet = True
    wp.init()
    mesh = wp.Mesh(
        points=wp.array(vertices.astype(np.float32), dtype=wp.vec3, device="cpu"),
        indices=wp.array(faces.astype(np.int32).reshape(-1), dtype=wp.int32, device="cpu"),
        support_winding_number=True,
    )
    inside = np.empty(len(points), dtype=bool)
    face = np.empty(len(points), dtype=np.int32)
    bary = np.empty((len(points), 2), dtype=np.float32)
    for s in range(0, len(points), _QUERY_BATCH):
        chunk = points[s : s + _QUERY_BATCH]
        q = wp.array(chunk.astype(np.float32), dtype=wp.vec3, device="cpu")
        sign = wp.zeros(len(chunk), dtype=wp.float32, device="cpu")
        fidx = wp.zeros(len(chunk), dtype=wp.int32, device="cpu")
        uv = wp.zeros(len(chunk), dtype=wp.vec2, device="cpu")
        wp.launch(_query_kernel(), dim=len(chunk), inputs=[mesh.id, q, _WINDING_ACCURACY],
                  outputs=[sign, fidx, uv], device="cpu")
        inside[s : s + len(chunk)] = sign.numpy() < 0.0
        face[s : s + len(chunk)] = fidx.numpy()
        bary[s : s + len(chunk)] = uv.numpy()
    tri = faces[face]
    u, v = bary[:, 0:1].astype(np.float64), bary[:, 1:2].astype(np.float64)
    w = u * skin_weights[tri[:, 0]] + v * skin_weights[tri[:, 1]] + (1 - u - v) * skin_weights[tri[:, 2]]
    return inside, w.argmax(1)


@functools.lru_cache(maxsize=1)
def _query_kernel():
    """warp kernel: winding-number sign and closest face of each point (built on first use)."""
    import warp as wp  # noqa: PLC0415  (heavy; imported on first use)

    @wp.kernel
    def query(mesh: wp.uint64, points: wp.array(dtype=wp.vec3), accuracy: float,
              sign: wp.array(dtype=float), face: wp.array(dtype=int), uv: wp.array(dtype=wp.vec2)):
        tid = wp.tid()
        q = wp.mesh_query_point_sign_winding_number(mesh, points[tid], 1.0e6, accuracy, 0.5)
        sign[tid] = q.sign
        face[tid] = q.face
        uv[tid] = wp.vec2(q.u, q.v)

    return query


def voxel_inertials(vertices: np.ndarray, faces: np.ndarray, skin_weights: np.ndarray,
                    pitch: float = VOXEL_PITCH, density: float = BODY_DENSITY) -> SegmentInertials:
    """Segment masses, CoMs and inertia tensors of a closed mesh from a voxel decomposition."""
    lo = vertices.min(0) - pitch
    hi = vertices.max(0) + pitch
    axes = [np.arange(lo[k] + pitch / 2, hi[k], pitch) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    inside, seg = _inside_and_segment(vertices, faces, skin_weights, grid)
    pts, seg = grid[inside], seg[inside]
    m_voxel = density * pitch**3
    counts = np.bincount(seg, minlength=NUM_JOINTS).astype(np.float64)
    if (counts == 0).any():
        raise ValueError(f"segments {np.flatnonzero(counts == 0).tolist()} received no voxels")
    mass = counts * m_voxel
    com = np.stack([np.bincount(seg, pts[:, k], NUM_JOINTS) for k in range(3)], 1) / counts[:, None]
    r = pts - com[seg]
    second = np.zeros((NUM_JOINTS, 3, 3))
    for a in range(3):
        for b in range(3):
            second[:, a, b] = np.bincount(seg, r[:, a] * r[:, b], NUM_JOINTS) * m_voxel
    # each voxel is a uniform cube: its own second moment is m h^2 / 12 per axis
    second += (mass * pitch**2 / 12.0)[:, None, None] * np.eye(3)
    inertia = np.trace(second, axis1=1, axis2=2)[:, None, None] * np.eye(3) - second
    return SegmentInertials(mass=mass, com=com, inertia=inertia, volume=counts * pitch**3)


def six_mass_points(mass: np.ndarray, com: np.ndarray, inertia: np.ndarray):
    """Six point masses per segment reproducing its mass, CoM and inertia exactly.

    m/6 at com +- d_k e_k along the principal axes e_k, d_k = sqrt(3 S_k / m), with
    S_k = (I1 + I2 + I3)/2 - I_k the principal second moments (docs/design.md).
    Returns positions (N, 6, 3) and masses (N, 6).
    """
    evals, evecs = np.linalg.eigh(inertia)  # columns are the principal axes
    s = np.clip(evals.sum(-1, keepdims=True) / 2.0 - evals, 0.0, None)
    d = np.sqrt(3.0 * s / mass[:, None])  # (N, 3)
    offsets = np.einsum("nak,nk->nka", evecs, d)  # (N, 3 axes, 3 coords)
    points = com[:, None, :] + np.concatenate([offsets, -offsets], 1)
    return points, np.repeat(mass[:, None] / 6.0, 6, axis=1)


def vertex_masses(vertices: np.ndarray, faces: np.ndarray, vertex_segment: np.ndarray,
                  segment_mass: np.ndarray) -> np.ndarray:
    """Each segment's mass spread over the vertices it dominates, by vertex area."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    v_area = np.bincount(faces.reshape(-1), np.repeat(area / 3.0, 3), len(vertices))
    seg_area = np.bincount(vertex_segment, v_area, NUM_JOINTS)
    if (seg_area <= 0).any():
        raise ValueError(f"segments {np.flatnonzero(seg_area <= 0).tolist()} dominate no vertex")
    return segment_mass[vertex_segment] * v_area / seg_area[vertex_segment]
