"""A synthetic body and synthetic clips: training runs with no anny and no data files.

``SyntheticPoser`` is a :class:`~humos_sim.train.losses.PoseFn`: every SMPL-22 segment is a
rigid box (8 vertices) around its joint on an approximate SMPL rest skeleton scaled by the
identity's height phenotype, posed with the body stage's forward kinematics and skinning
(``humos_sim.body.model.skin``); mass grows with the weight phenotype. Bodies of different
identities differ in leg length, so a motion copied onto another body penetrates or floats —
the signal the physics terms train on (HUMOS §3.3). ``SyntheticBank`` offers the same bodies
through the bank interface of ``humos_sim.body.BatchPoser``.

``synthetic_motions`` are procedural walks (hip/knee/shoulder swings, forward root motion,
vertical bob) at the learning frame rate.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from humos_sim.body.identity import ANNY_FIELDS
from humos_sim.body.model import skin
from humos_sim.data.motion import Motion
from humos_sim.data.rotations import rot_x, rot_z
from humos_sim.skeleton import JOINT_INDEX, NUM_JOINTS

# Approximate SMPL neutral rest T-pose joints (m; Z up, facing -Y, left +X), feet on the ground
# once the foot boxes (BOX_HALF) are added. Values rounded from the SMPL neutral template.
REST_JOINTS = np.array([
    [0.00, 0.00, 0.93], [0.06, 0.00, 0.84], [-0.06, 0.00, 0.84], [0.00, 0.00, 1.04],
    [0.10, 0.00, 0.47], [-0.10, 0.00, 0.47], [0.00, 0.00, 1.17], [0.09, 0.00, 0.09],
    [-0.09, 0.00, 0.09], [0.00, 0.00, 1.23], [0.11, -0.12, 0.03], [-0.11, -0.12, 0.03],
    [0.00, 0.00, 1.45], [0.08, 0.00, 1.37], [-0.08, 0.00, 1.37], [0.00, 0.00, 1.58],
    [0.18, 0.00, 1.38], [-0.18, 0.00, 1.38], [0.44, 0.00, 1.38], [-0.44, 0.00, 1.38],
    [0.70, 0.00, 1.38], [-0.70, 0.00, 1.38],
])
BOX_HALF = 0.03  # m, half edge of every segment box (ours): foot boxes reach z = 0 at rest
HEIGHT_SCALE = (0.85, 1.15)  # body scale at height phenotype 0 and 1 (ours; anny spans ~±15 %)
MASS_RANGE = (50.0, 100.0)  # kg at weight phenotype 0 and 1 (ours)
HEIGHT_INDEX = ANNY_FIELDS.index("height")
WEIGHT_INDEX = ANNY_FIELDS.index("weight")
WALK_SPEED = 1.0  # m/s, forward (-Y) speed of the synthetic walk (docs/design.md: walk ≈ 0.98 m/s)


class SyntheticPoser:
    """Box bodies over a scaled skeleton: ``__call__(identity_vectors, root, rotations)``."""

    def __init__(self) -> None:
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
        self._corners = torch.from_numpy(corners * BOX_HALF)  # (8, 3)
        self._rest = torch.from_numpy(REST_JOINTS)  # (22, 3)
        self._weights = torch.eye(NUM_JOINTS, dtype=torch.float64).repeat_interleave(8, dim=0)  # (176, 22)

    @property
    def num_vertices(self) -> int:
        return NUM_JOINTS * 8

    def scale(self, identity_vectors: Tensor) -> Tensor:
        """[B] body scale from the height phenotype."""
        lo, hi = HEIGHT_SCALE
        return lo + (hi - lo) * identity_vectors[:, HEIGHT_INDEX]

    def rest(self, identity_vectors: Tensor) -> tuple[Tensor, Tensor]:
        """Rest joints [B, 22, 3] and rest vertices [B, 176, 3] (grounded: min z = 0)."""
        s = self.scale(identity_vectors)[:, None, None]
        rest = self._rest.to(identity_vectors) * s
        verts = rest[:, :, None, :] + self._corners.to(identity_vectors) * s[..., None]
        return rest, verts.reshape(len(identity_vectors), self.num_vertices, 3)

    def masses(self, identity_vectors: Tensor) -> Tensor:
        """[B, V] vertex masses: the body mass spread evenly."""
        lo, hi = MASS_RANGE
        total = lo + (hi - lo) * identity_vectors[:, WEIGHT_INDEX]
        return (total / self.num_vertices)[:, None].expand(len(identity_vectors), self.num_vertices)

    def __call__(self, identity_vectors: Tensor, root_translation: Tensor, rotations: Tensor):
        vectors = identity_vectors.to(rotations)
        rest_j, rest_v = self.rest(vectors)
        posed = skin(rest_j[:, None], rest_v[:, None], self._weights.to(rotations), root_translation, rotations)
        return posed.vertices, posed.joints, self.masses(vectors)

    def standing_height(self, identity_vectors: Tensor) -> Tensor:
        """[B] pelvis height of the body standing in the rest pose."""
        return self._rest[0, 2].to(identity_vectors) * self.scale(identity_vectors)


class SyntheticBank:
    """K synthetic bodies behind the ``humos_sim.body.BatchPoser`` interface."""

    def __init__(self, identity_vectors: Tensor):
        self.identity_vectors = identity_vectors.detach().to(torch.float64)
        self._poser = SyntheticPoser()

    def pose(self, index: Tensor, root_translation: Tensor, rotations: Tensor):
        return self._poser(self.identity_vectors.to(rotations.device)[index], root_translation, rotations)


def synthetic_motions(count: int, frames: int, fps: float, seed: int = 0) -> list[Motion]:
    """``count`` procedural walks of ``frames`` frames for the reference (scale 1) body."""
    rng = np.random.default_rng(seed)
    motions = []
    for i in range(count):
        cadence = rng.uniform(0.8, 1.2)  # strides per second
        amp = rng.uniform(0.3, 0.6)  # hip swing (rad)
        speed = WALK_SPEED * rng.uniform(0.7, 1.3)
        heading = rng.uniform(-0.3, 0.3)
        t = np.arange(frames) / fps
        phase = 2 * np.pi * cadence * t + rng.uniform(0, 2 * np.pi)
        rot = np.tile(np.eye(3), (frames, NUM_JOINTS, 1, 1))
        rot[:, 0] = rot_z(np.full(frames, heading))
        # Flexion about +X swings a leg towards -Y (forward) for negative angles.
        rot[:, JOINT_INDEX["l_hip"]] = rot_x(-amp * np.sin(phase))
        rot[:, JOINT_INDEX["r_hip"]] = rot_x(amp * np.sin(phase))
        rot[:, JOINT_INDEX["l_knee"]] = rot_x(amp * np.clip(np.sin(phase + 1.2), 0, None))
        rot[:, JOINT_INDEX["r_knee"]] = rot_x(amp * np.clip(-np.sin(phase + 1.2), 0, None))
        rot[:, JOINT_INDEX["l_shoulder"]] = rot_x(0.5 * amp * np.sin(phase))
        rot[:, JOINT_INDEX["r_shoulder"]] = rot_x(-0.5 * amp * np.sin(phase))
        forward = np.stack([np.sin(heading) * speed * t, -np.cos(heading) * speed * t], axis=-1)
        bob = REST_JOINTS[0, 2] - 0.04 * amp + 0.02 * np.cos(2 * phase)
        root = np.concatenate([forward, bob[:, None]], axis=-1)
        motions.append(Motion(root_translation=root, rotations=rot, fps=fps, name=f"synthetic-walk-{i}"))
    return motions
