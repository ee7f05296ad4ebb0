"""anny backend: the open MakeHuman-based body model, re-rigged onto the SMPL-22 skeleton.

anny's 104-bone rig is collapsed onto the 22 SMPL segments: every anny bone belongs to the
segment of its nearest mapped ancestor (twist bones to their limb, spine05 to the pelvis,
spine03 to spine1, neck02/03 to the neck, fingers to the wrist, eyes to the head), except
the toes, which all belong to the SMPL foot segment. The skinning weights of a segment are
the sums of its bones' weights, so a vertex is blended over at most a few segments.

anny's rest pose is an A-pose with the legs apart; the template is re-posed once into
SMPL's T-pose (arms straight along the world X axis, legs vertical; see ``tpose_deltas``).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import torch

from humos_sim.body.identity import Identity
from humos_sim.skeleton import JOINT_NAMES, NUM_JOINTS

# SMPL-22 joint -> anny bone whose head is that joint (docs/design.md, "Pose convention").
SMPL_TO_ANNY: dict[str, str] = {
    "pelvis": "root", "l_hip": "upperleg01.L", "r_hip": "upperleg01.R",
    "spine1": "spine04", "l_knee": "lowerleg01.L", "r_knee": "lowerleg01.R",
    "spine2": "spine02", "l_ankle": "foot.L", "r_ankle": "foot.R", "spine3": "spine01",
    "l_foot": "toe2-1.L", "r_foot": "toe2-1.R", "neck": "neck01",
    "l_collar": "clavicle.L", "r_collar": "clavicle.R", "head": "head",
    "l_shoulder": "upperarm01.L", "r_shoulder": "upperarm01.R",
    "l_elbow": "lowerarm01.L", "r_elbow": "lowerarm01.R",
    "l_wrist": "wrist.L", "r_wrist": "wrist.R",
}
TOPOLOGIES = {"full": "anny", "low": "notoes_collapse10pc"}
"""Mesh resolutions: anny's default (13 718 vertices) and its low-resolution watertight
retopology (1 229 vertices)."""


@dataclasses.dataclass(frozen=True)
class Template:
    """A body in SMPL's rest T-pose, grounded (min z = 0), pelvis above the origin."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3) int64
    skin_weights: np.ndarray  # (V, 22), rows sum to 1
    joints: np.ndarray  # (22, 3)


@functools.lru_cache(maxsize=2)
def anny_model(resolution: str):
    """One anny model per resolution per process (its first build creates anny's cache)."""
    if resolution not in TOPOLOGIES:
        raise ValueError(f"resolution: expected one of {sorted(TOPOLOGIES)}, got {resolution!r}")
    import anny  # noqa: PLC0415  (heavy; imported on first use)

    return anny.Anny(topology=TOPOLOGIES[resolution], pose_parameterization="local-ref")


def bone_segments(bone_labels: list[str], bone_parents: list[int]) -> np.ndarray:
    """SMPL segment index of every anny bone (see the module docstring)."""
    mapped = {bone: JOINT_NAMES.index(j) for j, bone in SMPL_TO_ANNY.items()}
    segments = np.full(len(bone_labels), -1, dtype=np.int64)
    for i, label in enumerate(bone_labels):
        if label.startswith("toe"):
            segments[i] = JOINT_NAMES.index("l_foot" if label.endswith(".L") else "r_foot")
            continue
        b = i
        while bone_labels[b] not in mapped:
            b = bone_parents[b]
            if b < 0:
                raise ValueError(f"anny bone {label!r} has no mapped SMPL ancestor")
        segments[i] = mapped[bone_labels[b]]
    return segments


def segment_skin_weights(model) -> np.ndarray:
    """(V, 22) skinning weights of the SMPL segments (sums of their anny bones' weights)."""
    seg = torch.as_tensor(bone_segments(model.bone_labels, model.bone_parents))
    idx = model.vertex_bone_indices.long()
    w = model.vertex_bone_weights.to(torch.float64)
    out = torch.zeros(idx.shape[0], NUM_JOINTS, dtype=torch.float64)
    out.scatter_add_(1, seg[idx], w)
    out /= out.sum(1, keepdim=True)
    return out.numpy()


def _rotation_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Smallest rotation taking the direction of ``a`` onto the direction of ``b``."""
    a = a / a.norm()
    b = b / b.norm()
    axis = torch.linalg.cross(a, b)
    s, c = axis.norm(), torch.dot(a, b)
    if s < 1e-12:
        return torch.eye(3, dtype=torch.float64)
    k = axis / s
    kx = torch.tensor([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]], dtype=torch.float64)
    return torch.eye(3, dtype=torch.float64) + s * kx + (1 - c) * kx @ kx


def tpose_deltas(model, rest_heads: torch.Tensor) -> torch.Tensor:
    """(104, 4, 4) local-ref deltas taking anny's rest into SMPL's rest T-pose.

    Arms: each forearm is straightened onto its upper arm, then the whole arm is pointed
    along the world X axis (+X on the left, -X on the right). Legs: anny stands with its legs
    ~6 deg apart (ankles 10 cm outside the hips); each leg is turned so that hip -> ankle is
    vertical, as in SMPL and in mocap skeletons such as DeepMimic's, and the foot is turned
    back by the inverse rotation so the sole stays flat on the ground.
    """
    labels = list(model.bone_labels)
    deltas = torch.eye(4, dtype=torch.float64).repeat(len(labels), 1, 1)

    def head(bone: str) -> torch.Tensor:
        return rest_heads[labels.index(bone)].to(torch.float64)

    for side, sign in (("L", 1.0), ("R", -1.0)):
        shoulder, elbow, wrist = (head(f"{b}.{side}") for b in ("upperarm01", "lowerarm01", "wrist"))
        upper = elbow - shoulder
        deltas[labels.index(f"lowerarm01.{side}"), :3, :3] = _rotation_between(wrist - elbow, upper)
        target = torch.tensor([sign, 0.0, 0.0], dtype=torch.float64)
        deltas[labels.index(f"upperarm01.{side}"), :3, :3] = _rotation_between(upper, target)
        leg = head(f"foot.{side}") - head(f"upperleg01.{side}")
        down = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)
        turn = _rotation_between(torch.tensor([leg[0], 0.0, leg[2]], dtype=torch.float64), down)
        deltas[labels.index(f"upperleg01.{side}"), :3, :3] = turn
        deltas[labels.index(f"foot.{side}"), :3, :3] = turn.T
    return deltas


def build_template(identity: Identity, resolution: str = "full") -> Template:
    """Rest T-pose mesh, segment skinning weights and SMPL-22 joints for an anny identity."""
    if identity.backend != "anny":
        raise ValueError(f"anny backend cannot build a {identity.backend!r} identity")
    full = anny_model("full")
    phen = {k: torch.tensor([v], dtype=torch.float64) for k, v in identity.values.items()}
    with torch.no_grad():
        rest = full(phenotype_kwargs=phen)
        heads = rest["bone_poses"][0, :, :3, 3]
        deltas = tpose_deltas(full, heads)[None]
        posed = full(pose_parameters=deltas, phenotype_kwargs=phen)
        labels = list(full.bone_labels)
        joints = posed["bone_poses"][0, [labels.index(SMPL_TO_ANNY[j]) for j in JOINT_NAMES], :3, 3]
        model = full if resolution == "full" else anny_model(resolution)
        if model is not full:
            posed = model(pose_parameters=deltas, phenotype_kwargs=phen)
        verts = posed["vertices"][0].to(torch.float64)
    faces = model.get_triangular_faces().cpu().numpy().astype(np.int64)
    # Ground the rest mesh and put the pelvis above the origin.
    shift = torch.tensor([-joints[0, 0], -joints[0, 1], -verts[:, 2].min()], dtype=torch.float64)
    return Template(
        vertices=(verts + shift).numpy(),
        faces=faces,
        skin_weights=segment_skin_weights(model),
        joints=(joints.to(torch.float64) + shift).numpy(),
    )



__all__ = ["Template", "build_template", "bone_segments", "SMPL_TO_ANNY"]
