"""Fit an anny identity to a skeleton: the phenotype whose bone lengths best match.

Used to give unlabelled mocap (the DeepMimic clips) a source body. Bone lengths
do not depend on the pose, so anny's rest (A-pose) bone heads are compared directly. The
search is a grid over the phenotypes that set the skeleton (gender, height, proportions;
age fixed to a young adult, muscle and weight left at 0.5, which barely move the bones),
evaluated in one batched anny forward pass, then refined on a finer grid around the best.
"""

from __future__ import annotations

import itertools

import numpy as np
import torch

from humos_sim.body.anny_backend import SMPL_TO_ANNY, anny_model
from humos_sim.body.identity import ADULT_AGE, Identity
from humos_sim.skeleton import JOINT_INDEX, JOINT_NAMES

# Bones DeepMimic-like skeletons define without ambiguity (spine and collars are collapsed
# onto one chest joint there, so only pelvis -> neck is used for the trunk).
FIT_BONES: tuple[tuple[str, str], ...] = (
    ("l_hip", "l_knee"), ("l_knee", "l_ankle"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"),
    ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"),
    ("l_hip", "r_hip"), ("l_shoulder", "r_shoulder"), ("pelvis", "neck"),
)
COARSE_STEPS = 11  # ours: 0.1 steps over [0, 1] for height and proportions
FINE_HALF_WIDTH = 0.1  # ours: refine +-0.1 around the coarse optimum ...
FINE_STEPS = 11  # ... in 0.02 steps


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """[..., len(FIT_BONES)] lengths of ``FIT_BONES`` from joints [..., 22, 3]."""
    a = joints[..., [JOINT_INDEX[x] for x, _ in FIT_BONES], :]
    b = joints[..., [JOINT_INDEX[y] for _, y in FIT_BONES], :]
    return np.linalg.norm(a - b, axis=-1)


def _anny_joints(candidates: list[dict[str, float]]) -> np.ndarray:
    """Rest SMPL-22 joints (B, 22, 3) of anny bodies, one batched forward pass."""
    model = anny_model("full")
    phen = {k: torch.tensor([c[k] for c in candidates], dtype=torch.float64) for k in candidates[0]}
    with torch.no_grad():
        heads = model(phenotype_kwargs=phen)["bone_poses"][:, :, :3, 3]
    labels = list(model.bone_labels)
    return heads[:, [labels.index(SMPL_TO_ANNY[j]) for j in JOINT_NAMES]].numpy()


def _grid(genders, heights, proportions) -> list[dict[str, float]]:
    return [dict(gender=g, age=ADULT_AGE, muscle=0.5, weight=0.5, height=h, proportions=p)
            for g, h, p in itertools.product(genders, heights, proportions)]


def _best(candidates, target: np.ndarray) -> tuple[dict[str, float], float]:
    err = bone_lengths(_anny_joints(candidates)) - target
    rms = np.sqrt((err**2).mean(-1))
    i = int(rms.argmin())
    return candidates[i], float(rms[i])


def fit_anny_identity(rest_joints: np.ndarray, name: str = "fitted") -> tuple[Identity, float]:
    """(identity, RMS bone-length error in m) of the anny body that best fits ``rest_joints``."""
    target = bone_lengths(np.asarray(rest_joints, dtype=np.float64))
    coarse = np.linspace(0.0, 1.0, COARSE_STEPS)
    best, _ = _best(_grid((0.0, 1.0), coarse, coarse), target)

    def around(v):
        return np.clip(np.linspace(v - FINE_HALF_WIDTH, v + FINE_HALF_WIDTH, FINE_STEPS), 0.0, 1.0)

    genders = np.clip(np.linspace(best["gender"] - 0.5, best["gender"] + 0.5, 5), 0.0, 1.0)
    best, rms = _best(_grid(np.unique(genders), around(best["height"]), around(best["proportions"])), target)
    return Identity.anny(name=name, **{k: round(float(v), 4) for k, v in best.items()}), rms
