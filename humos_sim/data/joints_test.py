"""Joint positions -> Motion by inverse kinematics: real DeepMimic clips posed on a skeleton come
back onto the same joints, in any up axis and unit, and bones keep their directions on another
skeleton."""

import json

import numpy as np
import pytest

from eval.metrics import motion_metrics
from humos_sim import cli
from humos_sim.data import joints, load_motion
from humos_sim.data.deepmimic import rest_skeleton
from humos_sim.data.motion import Motion
from humos_sim.data.preprocess import ground
from humos_sim.data.rotations import rot_x
from humos_sim.errors import InputError
from humos_sim.skeleton import JOINT_INDEX, PARENTS, TPOSE_JOINTS

TPOSE = np.array(TPOSE_JOINTS)
OURS_TO_Y_UP = rot_x(-np.pi / 2)  # our +Z -> +Y, our -Y (facing) -> +Z: HumanML3D's axes


def test_tpose_joints_are_the_adult_male_rest(adult_male_body):
    assert np.abs(adult_male_body.rest_joints.double().numpy() - TPOSE).max() < 1e-4


@pytest.mark.parametrize("clip", ["walk", "cartwheel", "backflip"])
def test_positions_round_trip_on_the_same_skeleton(clip):
    motion = load_motion(f"deepmimic:{clip}")
    x = motion.joint_positions(TPOSE)
    back = joints.positions_to_motion(x, fps=motion.fps)
    assert np.abs(back.joint_positions(TPOSE) - x).max() < 1e-9
    assert np.abs(back.root_translation - x[:, 0]).max() < 1e-12
    # HumanML3D's axes (Y up, facing +Z) in centimetres, flattened to (T, 66)
    y_up = (x @ OURS_TO_Y_UP.T * 100.0).reshape(len(x), -1)
    assert np.allclose(OURS_TO_Y_UP @ [0, 0, 1], [0, 1, 0]) and np.allclose(OURS_TO_Y_UP @ [0, -1, 0], [0, 0, 1])
    again = joints.positions_to_motion(y_up, fps=motion.fps, scale=0.01)
    assert np.abs(again.joint_positions(TPOSE) - x).max() < 1e-9


def test_a_clip_that_starts_lying_needs_its_up_axis():
    motion = load_motion("deepmimic:getup_facedown")  # starts face down
    y_up = motion.joint_positions(TPOSE) @ OURS_TO_Y_UP.T
    back = joints.positions_to_motion(y_up, fps=motion.fps, up="+y")
    assert np.abs(back.joint_positions(TPOSE) - motion.joint_positions(TPOSE)).max() < 1e-9
    guessed = joints.positions_to_motion(y_up, fps=motion.fps)  # the first frame's "up" is horizontal
    standing = motion.joint_positions(TPOSE)[-1]
    assert standing[JOINT_INDEX["head"], 2] > 1.4  # it ends standing ...
    assert guessed.joint_positions(TPOSE)[-1, JOINT_INDEX["head"], 2] < 1.0  # ... which the guess lays down
    with pytest.raises(InputError, match="up: expected one of"):
        joints.positions_to_motion(y_up, up="y")


def test_bones_keep_their_directions_on_another_skeleton():
    motion = load_motion("deepmimic:run")
    x = motion.joint_positions(rest_skeleton())  # DeepMimic's bones, not anny's
    y = joints.positions_to_motion(x, fps=motion.fps).joint_positions(TPOSE)
    for j, p in enumerate(PARENTS):
        seen = x[:, j] - x[:, p]
        if p < 0 or np.linalg.norm(seen, axis=-1).min() < 1e-6:
            continue  # the root; DeepMimic's spine joints coincide
        bone = y[:, j] - y[:, p]
        cos = (seen * bone).sum(-1) / np.linalg.norm(seen, axis=-1) / np.linalg.norm(bone, axis=-1)
        # single-child bones exactly; the hips (two-vector pelvis fit) within anny's 5 degrees
        limit = np.cos(np.deg2rad(6.0)) if p == 0 else 1.0 - 1e-9
        assert cos.min() > limit, (j, cos.min())


def test_kabsch_is_a_rotation_fitting_rotated_vectors():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 3, 3))
    r = load_motion("deepmimic:walk").rotations[:4, 1]
    b = np.einsum("tij,tnj->tni", r, a)
    k = joints.kabsch(a, b)
    assert np.abs(k - r).max() < 1e-12 and np.allclose(np.linalg.det(k), 1.0)


def test_positions_files_and_bad_input(tmp_path, capsys):
    motion = load_motion("deepmimic:walk")
    path = tmp_path / "walk.npy"
    np.save(path, motion.joint_positions(TPOSE) @ OURS_TO_Y_UP.T)
    loaded = load_motion(path)
    assert loaded.fps == joints.POSITIONS_FPS and loaded.name == "walk"
    assert np.abs(loaded.joint_positions(TPOSE) - motion.joint_positions(TPOSE)).max() < 1e-9
    out = tmp_path / "walk.npz"
    assert cli.main(["motion", "convert", str(path), str(out), "--positions-fps", "30"]) == 0
    assert Motion.load(out).fps == 30.0
    bad = {"short": np.zeros((1, 22, 3)), "joints": np.zeros((5, 21, 3)), "cm": motion.joint_positions(TPOSE) * 100}
    for name, data in bad.items():
        np.save(tmp_path / f"{name}.npy", data)
    with pytest.raises(InputError, match="at least 2 frames"):
        load_motion(tmp_path / "short.npy")
    with pytest.raises(InputError, match=r"expected shape \(T, 22, 3\)"):
        load_motion(tmp_path / "joints.npy")
    with pytest.raises(InputError, match="pass scale"):
        load_motion(tmp_path / "cm.npy")
    lying = motion.joint_positions(TPOSE)
    ankles = (lying[0, JOINT_INDEX["l_ankle"]] + lying[0, JOINT_INDEX["r_ankle"]]) / 2.0
    lying[0, JOINT_INDEX["head"]] = ankles + [1.0, 1.0, 0.5]  # diagonal: no axis is up
    with pytest.raises(InputError, match="cannot tell the axis"):
        joints.positions_to_motion(lying)
    nan = motion.joint_positions(TPOSE)
    nan[3, 5, 1] = np.nan
    with pytest.raises(InputError, match="non-finite value at frame 3"):
        joints.positions_to_motion(nan)
    np.save(tmp_path / "obj.npy", np.array([{"motion": 1}], dtype=object))
    with pytest.raises(InputError, match="plain .npy array"):
        load_motion(tmp_path / "obj.npy")


def test_metrics_of_positions_match_the_motion_they_came_from(tmp_path, capsys, adult_male_body):
    """The kinematic metrics of a walk given as joint positions (the mesh's limb twist is lost)
    are the walk's own, to ~1 mm of float and the same stable frames."""
    rest = adult_male_body.rest_joints.double().numpy()
    walk = ground(load_motion("deepmimic:walk"), adult_male_body)
    path = tmp_path / "walk.npy"
    np.save(path, walk.joint_positions(rest))
    assert cli.main(["metrics", str(path), "--identity", "adult-male", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    want = motion_metrics(walk.replace(fps=joints.POSITIONS_FPS), adult_male_body).summary()
    assert abs(got["float_cm"] - want["float_cm"]) < 0.2 and got["penetrate_cm"] < 0.05
    assert abs(got["dyn_stability_pct"] - want["dyn_stability_pct"]) < 3.0
