"""Body: one identity's rest mesh, SMPL-22 skeleton, segment skinning and mass model.

Posing is linear blend skinning over the 22 SMPL segments in torch (differentiable in the
rotations and the root translation, batched over leading dimensions).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import logging
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from humos_sim.body import anny_backend, smpl_backend
from humos_sim.body import mass as mass_model
from humos_sim.body.identity import Identity
from humos_sim.errors import InputError
from humos_sim.io import atomic_write_bytes
from humos_sim.physics.losses import FOOT_CONTACT_HEIGHT
from humos_sim.skeleton import FOOT_JOINTS, NUM_JOINTS, PARENTS

log = logging.getLogger(__name__)
CACHE_VERSION = 2  # bump when the template or the mass model changes
RESOLUTIONS = ("full", "low")


class Posed(NamedTuple):
    vertices: torch.Tensor  # [..., T, V, 3]
    joints: torch.Tensor  # [..., T, 22, 3]
    global_rotations: torch.Tensor  # [..., T, 22, 3, 3]


_TENSOR_FIELDS = (
    "rest_vertices", "faces", "skin_weights", "vertex_segment", "rest_joints", "segment_mass",
    "segment_com", "segment_inertia", "segment_volume", "vertex_masses", "mass_point_rest",
    "mass_point_masses",
)


@dataclasses.dataclass
class Body:
    """A body in SMPL's rest T-pose (grounded, pelvis above the origin) with its mass model."""

    identity: Identity
    resolution: str
    rest_vertices: torch.Tensor  # (V, 3)
    faces: torch.Tensor  # (F, 3) long
    skin_weights: torch.Tensor  # (V, 22)
    vertex_segment: torch.Tensor  # (V,) long, dominant segment
    rest_joints: torch.Tensor  # (22, 3)
    segment_mass: torch.Tensor  # (22,)
    segment_com: torch.Tensor  # (22, 3), rest frame
    segment_inertia: torch.Tensor  # (22, 3, 3), about the CoM, world axes at rest
    segment_volume: torch.Tensor  # (22,)
    vertex_masses: torch.Tensor  # (V,)
    mass_point_rest: torch.Tensor  # (22, 6, 3)
    mass_point_masses: torch.Tensor  # (22, 6)

    # ---- figures --------------------------------------------------------------------------
    @property
    def total_mass(self) -> float:
        return float(self.segment_mass.sum())

    @property
    def volume(self) -> float:
        return float(self.segment_volume.sum())

    @property
    def height(self) -> float:
        """Top of the head above the ground in the rest pose (m)."""
        return float(self.rest_vertices[:, 2].max() - self.rest_vertices[:, 2].min())

    @property
    def num_vertices(self) -> int:
        return int(self.rest_vertices.shape[0])

    def foot_contact_heights(self, tolerance: float | None = None) -> torch.Tensor:
        """(4,) contact heights of the foot joints (``skeleton.FOOT_JOINTS``): a joint touches the
        ground when it is less than ``tolerance`` above its height in the grounded rest pose
        (the ankle joint stands ~8 cm above the sole, so an absolute 1.5 cm test never fires)."""
        tol = FOOT_CONTACT_HEIGHT if tolerance is None else tolerance
        return self.rest_joints[list(FOOT_JOINTS), 2] + tol

    def to(self, device=None, dtype=None) -> "Body":
        """A copy with float tensors on ``device`` in ``dtype`` (integer tensors keep theirs)."""
        moved = {}
        for name in _TENSOR_FIELDS:
            t = getattr(self, name)
            moved[name] = t.to(device=device, dtype=dtype if t.is_floating_point() else None)
        return dataclasses.replace(self, **moved)

    # ---- posing ---------------------------------------------------------------------------
    def pose(self, root_translation: torch.Tensor, rotations: torch.Tensor) -> Posed:
        """Posed vertices, joints and global rotations.

        Args:
            root_translation: [..., T, 3] world position of the pelvis joint.
            rotations: [..., T, 22, 3, 3] local joint rotations (root: global orientation).
        """
        return skin(self.rest_joints, self.rest_vertices, self.skin_weights, root_translation, rotations)

    def segment_transform(self, posed: Posed, points: torch.Tensor) -> torch.Tensor:
        """Points rigidly attached to segments, posed: points [22, K, 3] -> [..., T, 22, K, 3]."""
        rest = self.rest_joints.to(posed.joints)
        local = points.to(posed.joints) - rest[:, None, :]
        return torch.einsum("...jab,jkb->...jka", posed.global_rotations, local) + posed.joints[..., :, None, :]

    def posed_mass_points(self, posed: Posed) -> torch.Tensor:
        """[..., T, 132, 3] positions of the six mass points of every segment."""
        pts = self.segment_transform(posed, self.mass_point_rest)
        return pts.reshape(*pts.shape[:-3], NUM_JOINTS * 6, 3)

    def rest_pose(self, frames: int = 1, dtype=torch.float64):
        """(root_translation [T,3], rotations [T,22,3,3]) that reproduce the rest mesh."""
        rot = torch.eye(3, dtype=dtype).expand(frames, NUM_JOINTS, 3, 3).clone()
        return self.rest_joints[0].to(dtype).expand(frames, 3).clone(), rot


def skin(rest_joints: torch.Tensor, rest_vertices: torch.Tensor, skin_weights: torch.Tensor,
         root_translation: torch.Tensor, rotations: torch.Tensor) -> Posed:
    """Forward kinematics over the SMPL-22 tree and linear blend skinning.

    Args:
        rest_joints: [..., 22, 3] and rest_vertices: [..., V, 3], broadcastable against the
            batch dimensions of ``rotations`` (e.g. [B, 1, 22, 3] for per-sequence bodies).
        skin_weights: (V, 22).
        root_translation: [..., T, 3] world position of the pelvis joint.
        rotations: [..., T, 22, 3, 3] local joint rotations (root: global orientation).
    """
    if rotations.shape[-3:] != (NUM_JOINTS, 3, 3):
        raise ValueError(f"rotations: expected [..., 22, 3, 3], got {tuple(rotations.shape)}")
    if root_translation.shape[-1] != 3 or root_translation.shape[:-1] != rotations.shape[:-3]:
        raise ValueError(
            f"root_translation: expected {tuple(rotations.shape[:-3]) + (3,)}, "
            f"got {tuple(root_translation.shape)}"
        )
    rest = rest_joints.to(rotations)
    glob = [rotations[..., 0, :, :]]
    pos = [root_translation]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        bone = (rest[..., j, :] - rest[..., p, :]).unsqueeze(-1)
        glob.append(glob[p] @ rotations[..., j, :, :])
        pos.append(pos[p] + (glob[p] @ bone).squeeze(-1))
    g = torch.stack(glob, -3)  # [..., 22, 3, 3]
    joints = torch.stack(pos, -2)  # [..., 22, 3]
    offset = joints - (g @ rest.unsqueeze(-1)).squeeze(-1)  # segment j maps x -> G_j x + offset_j
    w = skin_weights.to(rotations)
    a = torch.einsum("vj,...jab->...vab", w, g)
    b = torch.einsum("vj,...ja->...va", w, offset)
    verts = (a @ rest_vertices.to(rotations).unsqueeze(-1)).squeeze(-1) + b
    return Posed(verts, joints, g)


class BatchPoser:
    """Poses a bank of K bodies of one topology, one body per sequence (training).

    ``pose(index [B], root_translation [B, T, 3], rotations [B, T, 22, 3, 3])`` returns the
    posed vertices/joints of body ``index[b]`` for sequence b, and ``vertex_masses[index]``.
    """

    def __init__(self, bodies: list[Body]):
        if not bodies:
            raise ValueError("bodies: expected at least one Body")
        w = bodies[0].skin_weights
        if any(b.skin_weights.shape != w.shape or not torch.equal(b.skin_weights, w) for b in bodies):
            raise ValueError("bodies: all bodies must share one topology and skinning")
        self.identities = [b.identity for b in bodies]
        self.skin_weights = w
        self.faces = bodies[0].faces
        self.rest_joints = torch.stack([b.rest_joints for b in bodies])
        self.rest_vertices = torch.stack([b.rest_vertices for b in bodies])
        self.vertex_masses = torch.stack([b.vertex_masses for b in bodies])
        self.identity_vectors = torch.tensor([i.vector() for i in self.identities], dtype=torch.float64)

    def to(self, device=None, dtype=None) -> "BatchPoser":
        for name in ("skin_weights", "rest_joints", "rest_vertices", "vertex_masses", "identity_vectors"):
            setattr(self, name, getattr(self, name).to(device=device, dtype=dtype))
        self.faces = self.faces.to(device=device)
        return self

    def pose(self, index: torch.Tensor, root_translation: torch.Tensor, rotations: torch.Tensor):
        rest_j = self.rest_joints[index][:, None]  # [B, 1, 22, 3]
        rest_v = self.rest_vertices[index][:, None]
        posed = skin(rest_j, rest_v, self.skin_weights, root_translation, rotations)
        return posed.vertices, posed.joints, self.vertex_masses[index].to(rotations)


# ---- building and caching ---------------------------------------------------------------------
def _build_arrays(identity: Identity, resolution: str) -> dict[str, np.ndarray]:
    build_template = (anny_backend if identity.backend == "anny" else smpl_backend).build_template
    full = build_template(identity, "full")
    inertials = mass_model.voxel_inertials(full.vertices, full.faces, full.skin_weights)
    points, point_masses = mass_model.six_mass_points(inertials.mass, inertials.com, inertials.inertia)
    tmpl = full if resolution == "full" else build_template(identity, resolution)
    vertex_segment = tmpl.skin_weights.argmax(1)
    return dict(
        rest_vertices=tmpl.vertices, faces=tmpl.faces, skin_weights=tmpl.skin_weights,
        vertex_segment=vertex_segment, rest_joints=full.joints,
        segment_mass=inertials.mass, segment_com=inertials.com, segment_inertia=inertials.inertia,
        segment_volume=inertials.volume,
        vertex_masses=mass_model.vertex_masses(tmpl.vertices, tmpl.faces, vertex_segment, inertials.mass),
        mass_point_rest=points, mass_point_masses=point_masses,
    )


def default_cache_dir() -> Path:
    """$HUMOS_SIM_CACHE_DIR, else ~/.cache/humos_sim."""
    return Path(os.environ.get("HUMOS_SIM_CACHE_DIR", Path.home() / ".cache" / "humos_sim"))


def _cache_path(identity: Identity, resolution: str, cache_dir: Path) -> Path:
    key = identity.key()
    if identity.backend == "smpl":  # the body also depends on the user's model files
        key = hashlib.sha256(f"{key}|{smpl_backend.model_fingerprint(identity.gender)}".encode()).hexdigest()[:16]
    return cache_dir / f"body_v{CACHE_VERSION}_{identity.backend}_{key}_{resolution}.npz"


def _atomic_savez(path: Path, arrays: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


_MEMO: dict[tuple[str, str, str], Body] = {}


def load_body(identity: Identity | str, resolution: str = "full", *, cache_dir: Path | str | None = None) -> Body:
    """The body of ``identity`` (built once, then cached on disk and in memory)."""
    identity = Identity.parse(identity)
    if resolution not in RESOLUTIONS:
        raise ValueError(f"resolution: expected one of {RESOLUTIONS}, got {resolution!r}")
    if identity.backend == "smpl" and resolution != "full":
        raise InputError(f"resolution {resolution!r} is not available for SMPL identities "
                         "(SMPL has a single 6 890-vertex mesh): use resolution 'full'")
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    memo_key = (identity.key(), resolution, str(cache_dir))
    if memo_key in _MEMO:
        return dataclasses.replace(_MEMO[memo_key], identity=identity)
    path = _cache_path(identity, resolution, cache_dir)
    if path.exists():
        with np.load(path) as data:
            arrays = {k: data[k] for k in _TENSOR_FIELDS}
    else:
        log.info("building body %s (%s) -> %s", identity.label, resolution, path)
        arrays = _build_arrays(identity, resolution)
        _atomic_savez(path, arrays)
    body = Body(identity=identity, resolution=resolution,
                **{k: torch.as_tensor(v) for k, v in arrays.items()})
    _MEMO[memo_key] = body
    return body
