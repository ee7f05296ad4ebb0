"""SMPL / SMPL-H backend on SYNTHETIC model files generated here (never real SMPL data).

The synthetic body is a ~1.2 m T-pose made of abutting axis-aligned boxes along the bones
(each box skinned to one joint), corners on a 1 cm lattice, so the voxel mass model at 1 cm
pitch counts the union volume exactly. A tiny cube around every joint (inside the boxes)
carries that joint's J_regressor row (its 8 corners, 1/8 each), so regressed joints are exact.
"""

from __future__ import annotations

import logging
import pickle
import sys

import numpy as np
import pytest
import scipy.sparse
import torch
import trimesh

from humos_sim import cli
from humos_sim.body import Identity, load_body, smpl_backend
from humos_sim.body.mass import BODY_DENSITY
from humos_sim.errors import InputError
from humos_sim.skeleton import JOINT_INDEX, NUM_JOINTS

pytest.importorskip("smplx")

# SMPL's 24-joint tree and SMPL-H's 52-joint tree (22 body joints + 2 x 15 finger joints).
SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
SMPLH_PARENTS = SMPL_PARENTS[:22] + [
    p for wrist, first in ((20, 22), (21, 37)) for f in range(5)
    for p in (wrist, first + 3 * f, first + 3 * f + 1)
]
NUM_BETAS = 10
JOINT_CUBE = 0.004  # m, edge of the tiny cube that regresses each joint
# Joints of the left side in SMPL canonical coordinates (cm; Y up, facing +Z, left +X);
# the right side mirrors x.
CENTRE_JOINTS_CM = {0: (0, 60, 0), 3: (0, 68, 0), 6: (0, 78, 0), 9: (0, 88, 0), 12: (0, 98, 0), 15: (0, 106, 0)}
LEFT_JOINTS_CM = {1: (8, 55, 0), 4: (8, 30, 0), 7: (8, 6, 0), 10: (8, 2, 8), 13: (4, 94, 0),
                  16: (14, 96, 0), 18: (34, 96, 0), 20: (52, 96, 0), 22: (58, 96, 0)}
RIGHT_OF = {1: 2, 4: 5, 7: 8, 10: 11, 13: 14, 16: 17, 18: 19, 20: 21, 22: 23}
# (joint, lower corner, upper corner) in cm, disjoint boxes that touch along faces.
CENTRE_BOXES_CM = [
    (0, (-13, 54, -7), (13, 66, 7)), (3, (-12, 66, -6), (12, 76, 6)), (6, (-12, 76, -6), (12, 84, 6)),
    (9, (-12, 84, -6), (12, 92, 6)), (12, (-2, 92, -3), (2, 102, 3)), (15, (-7, 102, -8), (7, 120, 8)),
]
LEFT_BOXES_CM = [
    (1, (3, 30, -5), (13, 54, 5)), (4, (4, 10, -4), (12, 30, 4)), (7, (4, 0, -4), (12, 10, 6)),
    (10, (4, 0, 6), (12, 4, 14)), (13, (2, 92, -5), (14, 100, 5)), (16, (14, 93, -3), (34, 99, 3)),
    (18, (34, 93, -3), (52, 99, 3)), (20, (52, 93, -2), (56, 99, 2)),
]
SMPL_HAND_BOX_CM = (22, (56, 93, -2), (62, 99, 2))  # SMPL's leaf hand joint


def finger_parts(first: int):
    """SMPL-H finger joints (cm) and boxes of the left hand: 5 fingers x 3 phalanges."""
    joints, boxes = {}, []
    for f in range(5):
        for k in range(3):
            j = first + 3 * f + k
            joints[j] = (57 + 2 * k, 96, -4 + 2 * f)
            boxes.append((j, (56 + 2 * k, 94, -5 + 2 * f), (58 + 2 * k, 98, -3 + 2 * f)))
    return joints, boxes


def mirror_box(lo, hi):
    return (-hi[0], lo[1], lo[2]), (-lo[0], hi[1], hi[2])


def skeleton(model_type: str):
    """(joints (J,3) m, boxes [(joint, lo m, hi m)]) of the synthetic body."""
    joints = dict(CENTRE_JOINTS_CM)
    boxes = list(CENTRE_BOXES_CM)
    left_joints, left_boxes = dict(LEFT_JOINTS_CM), list(LEFT_BOXES_CM)
    right_of = dict(RIGHT_OF)
    if model_type == "smpl":
        left_boxes.append(SMPL_HAND_BOX_CM)
    else:
        del left_joints[22], right_of[22]
        fj, fb = finger_parts(22)
        left_joints.update(fj)
        left_boxes += fb
        right_of.update({j: j + 15 for j in fj})
    for j, (x, y, z) in left_joints.items():
        joints[j] = (x, y, z)
        joints[right_of[j]] = (-x, y, z)
    for j, lo, hi in left_boxes:
        boxes.append((j, lo, hi))
        boxes.append((right_of[j], *mirror_box(lo, hi)))
    n = len(joints)
    joint_array = np.array([joints[j] for j in range(n)], dtype=np.float64) / 100.0
    return joint_array, [(j, np.array(lo) / 100.0, np.array(hi) / 100.0) for j, lo, hi in boxes]


def box_mesh(lo, hi):
    box = trimesh.creation.box(bounds=np.stack([lo, hi]))
    return np.asarray(box.vertices, dtype=np.float64), np.asarray(box.faces, dtype=np.int64)


def synthetic_model(model_type: str) -> dict:
    """A model dict in the SMPL / SMPL-H file layout smplx reads."""
    parents = SMPL_PARENTS if model_type == "smpl" else SMPLH_PARENTS
    joints, boxes = skeleton(model_type)
    num_joints = len(parents)
    verts, faces, owner = [], [], []
    parts = [(j, lo, hi) for j, lo, hi in boxes]
    parts += [(j, joints[j] - JOINT_CUBE / 2, joints[j] + JOINT_CUBE / 2) for j in range(num_joints)]
    cube_rows = {}
    for i, (j, lo, hi) in enumerate(parts):
        v, f = box_mesh(lo, hi)
        start = 8 * i
        if i >= len(boxes):
            cube_rows[j] = np.arange(start, start + 8)
        verts.append(v)
        faces.append(f + start)
        owner += [j] * 8
    v_template = np.concatenate(verts)
    num_verts = len(v_template)
    j_regressor = np.zeros((num_joints, num_verts))
    for j, rows in cube_rows.items():
        j_regressor[j, rows] = 1.0 / 8.0
    shapedirs = np.zeros((num_verts, 3, NUM_BETAS))
    shapedirs[:, :, 0] = 0.1 * v_template  # beta 0: 10 % uniform scale about the SMPL origin
    shapedirs[:, 0, 1] = 0.1 * v_template[:, 0]  # beta 1: 10 % wider (x)
    weights = np.zeros((num_verts, num_joints))
    weights[np.arange(num_verts), owner] = 1.0
    kintree = np.stack([np.array(parents, dtype=np.int64), np.arange(num_joints)])
    kintree[0, 0] = 2**32 - 1  # as in the released files (uint32 "no parent")
    data = {
        "v_template": v_template, "shapedirs": shapedirs,
        "posedirs": np.zeros((num_verts, 3, 9 * (num_joints - 1))),
        "J_regressor": scipy.sparse.csc_matrix(j_regressor) if model_type == "smpl" else j_regressor,
        "weights": weights, "kintree_table": kintree,
        "f": np.concatenate(faces).astype(np.uint32),
    }
    if model_type == "smplh":
        data.update(hands_componentsl=np.eye(45), hands_componentsr=np.eye(45),
                    hands_meanl=np.zeros(45), hands_meanr=np.zeros(45))
    return data


def write_smpl(folder, gender="NEUTRAL"):
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"SMPL_{gender}.pkl", "wb") as f:
        pickle.dump(synthetic_model("smpl"), f)
    return folder


def write_smplh(folder, gender="NEUTRAL", hand_pca=True):
    folder.mkdir(parents=True, exist_ok=True)
    data = synthetic_model("smplh")
    if not hand_pca:
        data = {k: v for k, v in data.items() if not k.startswith("hands_")}
    np.savez(folder / f"SMPLH_{gender}.npz", **data)
    return folder


def to_world(points):
    return np.asarray(points) @ smpl_backend.SMPL_TO_WORLD.T


@pytest.fixture(autouse=True)
def _no_model_dir(monkeypatch):
    """Each test starts without a configured model directory and leaves none behind."""
    monkeypatch.delenv(smpl_backend.MODEL_DIR_ENV, raising=False)
    smpl_backend.set_model_dir(None)
    yield
    smpl_backend.set_model_dir(None)


@pytest.fixture(scope="module")
def smpl_files(tmp_path_factory):
    return write_smpl(tmp_path_factory.mktemp("smpl_models"))


@pytest.fixture(scope="module")
def bodies(smpl_files, tmp_path_factory):
    """Bodies of the synthetic SMPL model: mean shape and beta 0 = +1 (10 % larger)."""
    cache = tmp_path_factory.mktemp("cache")
    smpl_backend.set_model_dir(smpl_files)
    try:
        mean = load_body(Identity(backend="smpl", betas=(0.0,) * NUM_BETAS, gender="neutral"), cache_dir=cache)
        large = load_body(Identity(backend="smpl", betas=(1.0,) + (0.0,) * (NUM_BETAS - 1), gender="neutral"),
                          cache_dir=cache)
    finally:
        smpl_backend.set_model_dir(None)
    return mean, large


def test_rest_joints_are_smpl_joints_in_our_frame(bodies):
    body, _ = bodies
    joints, _ = skeleton("smpl")
    expected = to_world(joints[:NUM_JOINTS])
    expected -= [expected[0, 0], expected[0, 1], 0.0]  # pelvis above the origin; feet already at z = 0
    np.testing.assert_allclose(body.rest_joints.numpy(), expected, atol=1e-6)
    assert float(body.rest_vertices[:, 2].min()) == pytest.approx(0.0, abs=1e-12)
    rj = body.rest_joints
    assert rj[JOINT_INDEX["l_wrist"], 0] > 0.4 > -0.4 > rj[JOINT_INDEX["r_wrist"], 0]  # left is +X
    assert rj[JOINT_INDEX["l_foot"], 1] < rj[JOINT_INDEX["l_ankle"], 1]  # toes point -Y (facing -Y)
    assert rj[JOINT_INDEX["head"], 2] > rj[JOINT_INDEX["pelvis"], 2] > rj[JOINT_INDEX["l_knee"], 2]  # Z up
    assert body.height == pytest.approx(1.20, abs=1e-6)


def test_mesh_and_mass_model(bodies):
    body, _ = bodies
    mesh = trimesh.Trimesh(body.rest_vertices.numpy(), body.faces.numpy(), process=False)
    assert mesh.is_watertight
    assert body.skin_weights.shape == (body.num_vertices, NUM_JOINTS)
    torch.testing.assert_close(body.skin_weights.sum(1), torch.ones(body.num_vertices, dtype=torch.float64))
    assert body.segment_mass.shape == (NUM_JOINTS,) and bool((body.segment_mass > 0).all())
    assert body.total_mass == pytest.approx(BODY_DENSITY * mesh.volume, rel=5e-3)
    # SMPL's leaf hand joints (22, 23) fold into the wrists: the hand boxes move with them
    hand = body.rest_vertices[:, 0].abs() > 0.565  # hand boxes' outer faces and hand-joint cubes
    assert int(hand.sum()) == 2 * (4 + 8)
    assert set(body.vertex_segment[hand].tolist()) == {JOINT_INDEX["l_wrist"], JOINT_INDEX["r_wrist"]}


def test_betas_change_the_body(bodies):
    mean, large = bodies
    assert large.height == pytest.approx(1.1 * mean.height, rel=1e-6)
    torch.testing.assert_close(large.rest_joints, 1.1 * mean.rest_joints, atol=1e-6, rtol=0)
    assert large.total_mass == pytest.approx(1.1**3 * mean.total_mass, rel=0.03)


def test_pose_mirrors_the_anny_interface(bodies):
    body, _ = bodies
    root, rot = body.rest_pose(frames=2)
    posed = body.pose(root, rot)
    assert posed.vertices.shape == (2, body.num_vertices, 3)
    assert posed.joints.shape == (2, NUM_JOINTS, 3) and posed.global_rotations.shape == (2, NUM_JOINTS, 3, 3)
    torch.testing.assert_close(posed.vertices[1], body.rest_vertices, atol=1e-12, rtol=0)
    # bend the left elbow 90 deg about +Z: the forearm and the folded hand follow it rigidly
    rz = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    rot = rot.clone()
    rot[:, JOINT_INDEX["l_elbow"]] = rz
    offset = torch.tensor([0.3, -0.2, 0.1], dtype=torch.float64)
    posed = body.pose(root + offset, rot)
    elbow = body.rest_joints[JOINT_INDEX["l_elbow"]]
    moved = body.vertex_segment == JOINT_INDEX["l_wrist"]
    moved &= body.rest_vertices[:, 0] > 0
    expected = (body.rest_vertices[moved] - elbow) @ rz.T + elbow + offset
    torch.testing.assert_close(posed.vertices[0][moved], expected, atol=1e-12, rtol=0)
    assert body.posed_mass_points(posed).shape == (2, 6 * NUM_JOINTS, 3)
    # batched and differentiable, like the anny bodies
    rot_b = rot.expand(3, 2, NUM_JOINTS, 3, 3).clone().requires_grad_(True)
    body.pose(root.expand(3, 2, 3), rot_b).vertices.sum().backward()
    assert rot_b.grad is not None and torch.isfinite(rot_b.grad).all()


def test_smplh_is_preferred_and_fingers_fold_into_wrists(tmp_path):
    write_smpl(tmp_path)
    write_smplh(tmp_path)
    smpl_backend.set_model_dir(tmp_path)
    identity = Identity(backend="smpl", betas=(0.0, 1.0), gender="neutral")
    assert smpl_backend.find_model_file("neutral") == (tmp_path / "SMPLH_NEUTRAL.npz", "smplh")
    tmpl = smpl_backend.build_template(identity)
    data = synthetic_model("smplh")
    assert data["weights"].shape[1] == 52
    owner = data["weights"].argmax(1)
    expected = np.where(owner >= 37, JOINT_INDEX["r_wrist"], np.where(owner >= 22, JOINT_INDEX["l_wrist"], owner))
    np.testing.assert_array_equal(tmpl.skin_weights.argmax(1), expected)
    np.testing.assert_array_equal(tmpl.skin_weights.max(1), 1.0)
    assert (owner >= 22).sum() == 2 * 15 * 8 * 2  # finger boxes and finger-joint cubes
    # beta 1 widens x by 10 %; the pelvis stays above the origin
    joints, _ = skeleton("smplh")
    expected_joints = to_world(joints[:NUM_JOINTS]) * [1.1, 1.0, 1.0]
    np.testing.assert_allclose(tmpl.joints, expected_joints, atol=1e-6)
    assert trimesh.Trimesh(tmpl.vertices, tmpl.faces, process=False).is_watertight


def test_smplh_file_without_hand_pca_loads(tmp_path):
    smpl_backend.set_model_dir(write_smplh(tmp_path, gender="MALE", hand_pca=False))
    tmpl = smpl_backend.build_template(Identity(backend="smpl", betas=(), gender="male"))
    assert tmpl.skin_weights.shape[1] == NUM_JOINTS and tmpl.vertices[:, 2].min() == pytest.approx(0.0)


def test_smplx_output_stays_off_stdout(tmp_path, capsys):
    smpl_backend.set_model_dir(write_smpl(tmp_path))
    smpl_backend.build_template(Identity(backend="smpl", betas=(0.5,), gender="neutral"))
    assert capsys.readouterr().out == ""


def test_extra_betas_beyond_the_model_warn(tmp_path, caplog):
    smpl_backend.set_model_dir(write_smpl(tmp_path))
    betas = (0.0,) * 10 + (0.3,) * 6
    with caplog.at_level(logging.WARNING, logger=smpl_backend.__name__):
        tmpl = smpl_backend.build_template(Identity(backend="smpl", betas=betas, gender="neutral"))
    assert "16 betas" in caplog.text and "ignored" in caplog.text
    assert tmpl.vertices[:, 2].max() == pytest.approx(1.20, abs=1e-6)


def test_low_resolution_is_refused(smpl_files):
    smpl_backend.set_model_dir(smpl_files)
    with pytest.raises(InputError, match="'low' is not available for SMPL"):
        smpl_backend.build_template(Identity(backend="smpl", gender="neutral"), "low")


def test_missing_smplx_says_what_to_install(smpl_files, monkeypatch):
    smpl_backend.set_model_dir(smpl_files)
    monkeypatch.setitem(sys.modules, "smplx", None)  # makes `import smplx` raise ImportError
    with pytest.raises(InputError) as info:
        smpl_backend.build_template(Identity(backend="smpl", gender="neutral"))
    message = str(info.value)
    assert "'smplx', which is not installed" in message
    assert 'pip install -e ".[smpl]"' in message and "non-commercial" in message
    assert "SMPL_{MALE,FEMALE,NEUTRAL}.pkl" in message and "--smpl-model-dir" in message


def test_missing_files_say_where_they_go(tmp_path, smpl_files, monkeypatch):
    identity = Identity(backend="smpl", gender="female")
    with pytest.raises(InputError, match="no SMPL model directory is set.*HUMOS_SIM_SMPL_DIR"):
        smpl_backend.build_template(identity)
    monkeypatch.setenv(smpl_backend.MODEL_DIR_ENV, str(tmp_path / "absent"))
    with pytest.raises(InputError, match="is not a directory"):
        smpl_backend.build_template(identity)
    monkeypatch.setenv(smpl_backend.MODEL_DIR_ENV, str(smpl_files))  # holds only SMPL_NEUTRAL.pkl
    with pytest.raises(InputError) as info:
        smpl_backend.build_template(identity)
    message = str(info.value)
    assert "no SMPL model file for gender 'female'" in message
    assert "SMPLH_FEMALE.pkl, SMPLH_FEMALE.npz" in message and "SMPL_FEMALE.pkl" in message
    assert "HUMOS_SIM_SMPL_DIR" in message and "--smpl-model-dir" in message
    assert 'pip install -e ".[smpl]"' in message


def test_bad_model_file_is_an_input_error(tmp_path):
    (tmp_path / "SMPL_NEUTRAL.pkl").write_bytes(b"not a pickle")
    smpl_backend.set_model_dir(tmp_path)
    with pytest.raises(InputError, match="could not read SMPL model file"):
        smpl_backend.build_template(Identity(backend="smpl", gender="neutral"))


def test_cli_flag_sets_the_directory(smpl_files, monkeypatch, capsys):
    monkeypatch.setenv(smpl_backend.MODEL_DIR_ENV, "/nonexistent")
    with pytest.raises(InputError):
        smpl_backend.model_dir()
    ident = smpl_files / "ident.json"
    ident.write_text('{"backend": "smpl", "betas": [0.0], "gender": "neutral"}')
    monkeypatch.setenv("HUMOS_SIM_CACHE_DIR", str(smpl_files / "cache"))
    assert cli.main(["--smpl-model-dir", str(smpl_files), "body", "--identity", str(ident), "--json"]) == 0
    assert smpl_backend.model_dir() == smpl_files
    assert '"mass_kg"' in capsys.readouterr().out
    assert cli.main(["--smpl-model-dir", "/nonexistent", "body", "--identity", str(ident)]) == 2
