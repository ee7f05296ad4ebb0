"""BVH reading and writing: our export round-trips, foreign rigs (other names, axes, units,
channel orders, extra joints, hanging or A-pose arms at rest) of the real DeepMimic walk are read back
onto the same joint positions, and malformed files are refused with the line."""

import json

import numpy as np
import pytest

from humos_sim import cli
from humos_sim.data import bvh, load_motion
from humos_sim.data.deepmimic import SOURCE_PHENOTYPES, rest_skeleton
from humos_sim.data.motion import Motion
from humos_sim.data.rotations import geodesic_angle, rot_y
from humos_sim.errors import InputError
from humos_sim.skeleton import JOINT_INDEX, JOINT_NAMES, PARENTS

ARMS = ("shoulder", "elbow", "wrist")


def arm_down(side: str, angle: float) -> np.ndarray:
    """The T-pose arm of ``side`` lowered by ``angle`` (pi/2: hanging, pi/4: an A-pose)."""
    return rot_y(angle if side == "l" else -angle)


@pytest.fixture(scope="module")
def walk():
    return load_motion("deepmimic:walk")


def _ours_to_file(up: str, facing: str, left: str) -> np.ndarray:
    """Columns: the file vectors of our +X (left), +Y (backwards), +Z (up)."""
    axis = {"+x": [1, 0, 0], "-x": [-1, 0, 0], "+y": [0, 1, 0], "-y": [0, -1, 0], "+z": [0, 0, 1], "-z": [0, 0, -1]}
    return np.array([axis[left], -np.array(axis[facing]), axis[up]], dtype=float).T


def foreign_clip(motion, rest, names, M, scale, order="ZXY", arms_down=0.0, extra=()):
    """``motion`` on skeleton ``rest`` written as another rig would: joint ``names``
    (SMPL -> file name, None = the rig lacks it), file axes ``M`` (ours -> file), ``scale``
    metres per unit, Euler ``order``, arms lowered by ``arms_down`` (rad) at rest, and ``extra`` joints
    ``(name, parent SMPL joint, child SMPL joint or None)`` the reader must ignore: an
    intermediate joint halfway to the child, or (child None) a finger beyond a wrist."""
    world_ours = motion.global_rotations()
    align = {f"{s}_{a}": arm_down(s, arms_down) for s in "lr" for a in ARMS} if arms_down else {}
    rest_world = [align.get(n, np.eye(3)) for n in JOINT_NAMES]
    pos = np.zeros_like(rest)  # the rig's rest pose, our axes
    for j, p in enumerate(PARENTS):
        if p >= 0:
            pos[j] = pos[p] + rest_world[p] @ (rest[j] - rest[p])
    file_names, parents, points, worlds = [], [], [], []
    index = {}
    for j, name in enumerate(JOINT_NAMES):
        if names.get(name) is None:
            continue
        p = PARENTS[j]
        while p >= 0 and names.get(JOINT_NAMES[p]) is None:
            p = PARENTS[p]
        parent = index[JOINT_NAMES[p]] if p >= 0 else -1
        g = world_ours[:, j] @ rest_world[j].T
        for x_name, x_parent, x_child in extra:
            if x_child == name:  # an intermediate joint between parent and this one
                file_names.append(x_name)
                parents.append(parent)
                points.append((pos[j] + pos[JOINT_INDEX[x_parent]]) / 2.0)
                worlds.append(worlds[parent])
                parent = len(file_names) - 1
        index[name] = len(file_names)
        file_names.append(names[name])
        parents.append(parent)
        points.append(pos[j])
        worlds.append(g)
    for x_name, x_parent, x_child in extra:
        if x_child is None:  # a finger along the hand
            k = index[x_parent]
            file_names.append(x_name)
            parents.append(k)
            points.append(pos[JOINT_INDEX[x_parent]] + rest_world[JOINT_INDEX[x_parent]] @ np.array(
                [0.08 if x_parent.startswith("l_") else -0.08, 0.0, 0.0]))
            worlds.append(worlds[k])
    points = np.array(points)
    offsets = np.array([(points[k] - (points[p] if p >= 0 else 0.0)) @ M.T / scale for k, p in enumerate(parents)])
    rot = tuple(f"{a}rotation" for a in order)
    leaves = set(range(len(file_names))) - set(parents)
    skeleton = bvh.BvhSkeleton(
        names=tuple(file_names), parents=tuple(parents), offsets=offsets,
        channels=tuple(bvh.POSITION_CHANNELS + rot if p < 0 else rot for p in parents),
        end_sites={k: offsets[k] * 0.5 for k in sorted(leaves)})
    world_file = M @ np.stack(worlds, 1) @ M.T
    clip = bvh.clip_from_pose(skeleton, world_file, motion.root_translation @ M.T / scale, 1.0 / motion.fps)
    return bvh.parse_bvh(bvh.format_bvh(clip))


def test_export_round_trip(walk, tmp_path):
    rest = rest_skeleton()
    path = bvh.write_bvh(walk, rest, tmp_path / "walk.bvh")
    assert [p.name for p in tmp_path.iterdir()] == ["walk.bvh"]
    clip = bvh.read_bvh(path)
    assert set(clip.skeleton.names) == set(JOINT_NAMES) and clip.skeleton.channels[0][:3] == bvh.POSITION_CHANNELS
    back = load_motion(path)
    assert back.num_frames == walk.num_frames and abs(back.fps - walk.fps) < 1e-6
    assert geodesic_angle(back.rotations, walk.rotations).max() < 1e-6
    assert np.abs(back.root_translation - walk.root_translation).max() < 1e-7
    # the file is Y up, centimetres: the pelvis stands ~90 cm up the file's +Y
    assert 80.0 < clip.frames[0, 1] < 100.0
    # its own rest skeleton comes back too, pelvis at the origin
    assert np.abs(bvh.smpl_rest_joints(clip) - (rest - rest[0])).max() < 1e-7


BIOVISION = dict(bvh.JOINT_MAPS["biovision"])


@pytest.mark.parametrize("names, axes, scale, order, extra, arms", [
    # Biovision names, up +Y facing +X, millimetres, YXZ Euler: no spine2, no toes
    (BIOVISION, ("+y", "+x", "-z"), 0.001, "YXZ", (), np.pi / 2),
    # CMU names and LHipJoint/RHipJoint between hips and legs, fingers; Z up facing -Y; inches
    (bvh.JOINT_MAPS["cmu"], ("+z", "-y", "+x"), 0.0254, "ZYX",
     (("LHipJoint", "pelvis", "l_hip"), ("RHipJoint", "pelvis", "r_hip"),
      ("LeftHandIndex1", "l_wrist", None), ("RightHandIndex1", "r_wrist", None)), np.pi / 2),
    # Mixamo names with their namespace, Y up facing +Z, centimetres, XYZ Euler
    ({k: v and f"mixamorig:{v}" for k, v in bvh.JOINT_MAPS["mixamo"].items()}, ("+y", "+z", "+x"), 0.01, "XYZ", (),
     np.pi / 2),
    # SMPL names (SMPL -> BVH converters) in an A-pose, Y up facing -X, metres; the Unreal mannequin
    (bvh.JOINT_MAPS["smpl"], ("+y", "-x", "+z"), 1.0, "ZYX", (), np.pi / 4),
    (bvh.JOINT_MAPS["unreal"], ("+y", "+z", "+x"), 0.01, "XZY", (), np.pi / 2),
])
def test_foreign_rigs_with_lowered_arms_give_the_same_joints(walk, names, axes, scale, order, extra, arms):
    rest = rest_skeleton()
    clip = foreign_clip(walk, rest, names, _ours_to_file(*axes), scale, order, arms_down=arms, extra=extra)
    explicit = scale if scale == 0.0254 else None
    if explicit:  # inches are not told from a child in centimetres: the reader asks
        with pytest.raises(InputError, match="pass scale"):
            bvh.bvh_to_motion(clip)
    motion = bvh.bvh_to_motion(clip, scale=explicit)
    # the lowered arms are recognised and turned back into the T-pose; legs are not touched;
    # axes, unit, missing and extra joints are what the rig has
    d = bvh.describe(clip, scale=explicit)
    assert sorted(d["aligned"]) == sorted(f"{s}_{a}" for s in "lr" for a in ARMS)
    assert (d["up_axis"], d["left_axis"], d["metres_per_unit"]) == (axes[0], axes[2], scale)
    assert d["missing"] == [n for n in JOINT_NAMES if names.get(n) is None]
    assert d["ignored"] == [x[0] for x in extra] and d["naming"] in bvh.JOINT_MAPS
    err = np.abs(motion.joint_positions(rest) - walk.joint_positions(rest)).max()
    assert err < 1e-5, err
    # a joint the rig lacks turns with its parent
    missing = [JOINT_INDEX[n] for n, v in names.items() if v is None]
    assert np.abs(motion.rotations[:, missing] - np.eye(3)).max(initial=0.0) < 1e-9
    # the rig's rest skeleton, turned into the T-pose, is DeepMimic's (joints it lacks sit at their parent)
    rig_rest = bvh.smpl_rest_joints(clip, scale=explicit)
    present = [JOINT_INDEX[n] for n, v in names.items() if v is not None]
    assert np.abs(rig_rest[present] - (rest - rest[0])[present]).max() < 1e-5
    # read as a T-pose, the arms hang lower than the walk swings them
    as_tpose = bvh.bvh_to_motion(clip, scale=explicit, rest="tpose")
    wrist = JOINT_INDEX["l_wrist"]
    assert np.abs(as_tpose.joint_positions(rest)[:, wrist] - walk.joint_positions(rest)[:, wrist]).max() > 0.2


def test_fit_identity_of_the_exported_walk(walk, tmp_path):
    path = bvh.write_bvh(walk, rest_skeleton(), tmp_path / "walk.bvh")
    motion = bvh.load_bvh(path, fit_identity=True)
    for key, value in SOURCE_PHENOTYPES.items():
        assert abs(motion.source_identity.values[key] - value) < 1e-3, key


def test_joint_maps_and_bad_maps(walk):
    clip = bvh.parse_bvh(bvh.format_bvh(bvh.motion_to_bvh(walk, rest_skeleton())))
    assert bvh.resolve_map(clip.skeleton) == bvh.resolve_map(clip.skeleton, "humos-sim")
    with pytest.raises(InputError, match="no known naming"):
        bvh.resolve_map(bvh.BvhSkeleton(("Root",), (-1,), np.zeros((1, 3)), (("Xposition",),), {}))
    with pytest.raises(InputError, match="joint_map: expected one of"):
        bvh.resolve_map(clip.skeleton, "vicon")
    with pytest.raises(InputError, match="'l_knee' needs a file joint"):
        bvh.resolve_map(clip.skeleton, {**bvh.JOINT_MAPS["humos-sim"], "l_knee": None})
    with pytest.raises(InputError, match="has no joint 'LeftKnee'"):
        bvh.resolve_map(clip.skeleton, {**bvh.JOINT_MAPS["humos-sim"], "l_knee": "LeftKnee"})
    with pytest.raises(InputError, match="unknown SMPL joint 'l_toe'"):
        bvh.resolve_map(clip.skeleton, {**bvh.JOINT_MAPS["humos-sim"], "l_toe": "l_foot"})
    with pytest.raises(InputError, match="rest: expected one of"):
        bvh.bvh_to_motion(clip, rest="apose")
    with pytest.raises(InputError, match="scale: expected"):
        bvh.bvh_to_motion(clip, scale=-1.0)


HEADER = ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"
          "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n")


@pytest.mark.parametrize("text, message", [
    ("ROOT Hips", "line 1: expected 'HIERARCHY'"),
    (HEADER.replace("Zrotation", "Zrot"), "unknown channel 'Zrot'"),
    (HEADER + "  End Site\n  {\n    OFFSET 0 1 x\n  }\n}\n", "line 8: OFFSET: expected a number"),
    (HEADER + "  Joint Spine\n", "line 6: expected JOINT, End Site"),
    (HEADER + "}\nMOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0 0 0 0\n", "expected 2 frames of 6 channel values"),
    (HEADER + "}\nMOTION\nFrames: 2\nFrame Time: 0\n", "Frame Time: expected seconds > 0"),
    (HEADER + "}\nMOTION\nFrames: 1\n", "Frames: expected a whole number >= 2"),
    (HEADER + "}\nMOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0 0 0 0\n0 0 0 0 0 nan\n", "non-finite value at frame 1"),
    (HEADER, "unexpected end of file"),
])
def test_malformed_files_name_the_problem(text, message):
    with pytest.raises(InputError, match=message):
        bvh.parse_bvh(text)


def test_cli_converts_to_and_from_bvh(walk, tmp_path, capsys, adult_male_body):
    out = tmp_path / "walk.bvh"
    assert cli.main(["motion", "convert", "deepmimic:walk", str(out), "--identity", "adult-male"]) == 0
    back = tmp_path / "back.npz"
    assert cli.main(["motion", "convert", str(out), str(back), "--bvh-map", "humos-sim"]) == 0
    motion = Motion.load(back)
    assert geodesic_angle(motion.rotations, walk.rotations).max() < 1e-6
    rest = adult_male_body.rest_joints.double().numpy()
    assert np.abs(bvh.smpl_rest_joints(bvh.read_bvh(out)) - (rest - rest[0])).max() < 1e-6
    capsys.readouterr()
    assert cli.main(["motion", "info", str(out), "--json"]) == 0
    read = json.loads(capsys.readouterr().out)["bvh"]
    assert (read["naming"], read["up_axis"], read["left_axis"], read["metres_per_unit"]) == (
        "humos-sim", "+y", "+x", 0.01)
    assert read["aligned"] == read["missing"] == read["ignored"] == []
    assert cli.main(["motion", "convert", "deepmimic:walk", str(tmp_path / "x.npz"), "--scale", "0.01"]) == 2
    assert "--scale: only for a .bvh or .npy IN" in capsys.readouterr().err
    assert cli.main(["motion", "convert", str(out), str(tmp_path / "x.npz"), "--scale", "0"]) == 2
    assert "--scale: expected a number > 0" in capsys.readouterr().err
    assert cli.main(["motion", "convert", str(out), str(tmp_path / "x.npz"), "--positions-fps", "30"]) == 2
    assert "--positions-fps: only for a .npy IN" in capsys.readouterr().err
    assert cli.main(["motion", "convert", "deepmimic:walk", str(tmp_path / "x.npz"), "--identity", "adult-male"]) == 2
    assert "--identity: only for an OUT.bvh" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()
