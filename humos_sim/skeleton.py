"""The canonical skeleton: the 22 SMPL body joints in SMPL order (docs/design.md, Conventions).

Identity rotations put a body in SMPL's rest convention after the Y-up -> Z-up change that
AMASS applies: a T-pose, Z up, facing -Y, the body's left side towards +X.
"""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2", "l_ankle",
    "r_ankle", "spine3", "l_foot", "r_foot", "neck", "l_collar", "r_collar", "head",
    "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist",
)
PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
)
NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

# A T-pose skeleton (m; Z up, facing -Y, left +X): the rest joints of the anny ``adult-male``
# preset (``humos_sim.body.load_body("adult-male").rest_joints``, anny 0.6.2, rounded to 0.1 mm;
# humos_sim/data/joints_test.py re-derives them). The default rest of joint-position input
# (``humos_sim.data.joints``) and the T-pose bones BVH rest poses are compared with.
TPOSE_JOINTS: tuple[tuple[float, float, float], ...] = (
    (0.0000, 0.0000, 0.9506),  # pelvis
    (0.1189, 0.0102, 0.9460),  # l_hip
    (-0.1189, 0.0102, 0.9460),  # r_hip
    (0.0000, 0.0345, 1.0404),  # spine1
    (0.1209, -0.0246, 0.5308),  # l_knee
    (-0.1209, -0.0246, 0.5308),  # r_knee
    (0.0000, 0.0390, 1.1850),  # spine2
    (0.1189, 0.0059, 0.0782),  # l_ankle
    (-0.1189, 0.0059, 0.0782),  # r_ankle
    (0.0000, 0.0654, 1.3096),  # spine3
    (0.1162, -0.1516, 0.0319),  # l_foot
    (-0.1162, -0.1516, 0.0319),  # r_foot
    (0.0000, 0.0285, 1.5331),  # neck
    (0.0229, 0.0087, 1.4582),  # l_collar
    (-0.0229, 0.0087, 1.4582),  # r_collar
    (0.0000, -0.0082, 1.6323),  # head
    (0.1958, 0.0134, 1.4342),  # l_shoulder
    (-0.1958, 0.0134, 1.4342),  # r_shoulder
    (0.4709, 0.0134, 1.4342),  # l_elbow
    (-0.4709, 0.0134, 1.4342),  # r_elbow
    (0.7408, 0.0134, 1.4342),  # l_wrist
    (-0.7408, 0.0134, 1.4342),  # r_wrist
)

# Ours: a person (about 1 m to 3.5 m tall) stands with the head joint 0.8 m to 3 m above the
# ankles; tells units (BVH) and checks metres (joint positions).
HEAD_ABOVE_ANKLES_M = (0.8, 3.0)

# Foot joints used by the slide loss and the Skate metric (HUMOS §3.3: ankles and feet).
FOOT_JOINTS: tuple[int, ...] = (7, 8, 10, 11)
# Segments allowed to touch the ground without counting as a fall (tracking).
FOOT_SEGMENTS: tuple[int, ...] = (7, 8, 10, 11)

# Left <-> right partner of every joint (mirroring).
MIRROR: tuple[int, ...] = tuple(
    JOINT_INDEX[n.replace("l_", "#").replace("r_", "l_").replace("#", "r_")]
    if n[:2] in ("l_", "r_") else i
    for i, n in enumerate(JOINT_NAMES)
)
