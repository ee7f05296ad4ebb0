import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from humos_sim.body.identity import Identity
from humos_sim.data import load_motion
from humos_sim.data.motion import (
    Motion,
    forward_kinematics,
    global_rotations,
    local_rotations,
    mean_root_speed,
)
from humos_sim.errors import InputError
from humos_sim.skeleton import NUM_JOINTS, PARENTS


def random_motion(frames=12, fps=30.0, seed=0, **kw) -> Motion:
    rng = np.random.default_rng(seed)
    rot = Rotation.random(frames * NUM_JOINTS, random_state=seed).as_matrix().reshape(frames, NUM_JOINTS, 3, 3)
    return Motion(rng.normal(size=(frames, 3)), rot, fps, **kw)


def test_construction_copies_and_freezes_arrays():
    m = random_motion()
    assert m.num_frames == 12 and m.fps == 30.0
    assert np.isclose(m.duration, 11 / 30)
    assert m.root_translation.dtype == np.float64
    with pytest.raises(ValueError):
        m.root_translation[0, 0] = 1.0


@pytest.mark.parametrize(
    "change, field",
    [
        (dict(root_translation=np.zeros((12, 2))), "root_translation"),
        (dict(rotations=np.tile(np.eye(3), (12, 21, 1, 1))), "rotations"),
        (dict(root_translation=np.zeros((11, 3))), "root_translation"),
        (dict(fps=0.0), "fps"),
        (dict(fps=float("nan")), "fps"),
        (dict(fps="30"), "fps"),
        (dict(name=3), "name"),
        (dict(source_identity="adult-male"), "source_identity"),
    ],
)
def test_bad_fields_are_named(change, field):
    with pytest.raises(InputError, match=field):
        random_motion().replace(**change)


def test_non_finite_and_non_rotation_and_too_short():
    m = random_motion()
    root = m.root_translation.copy()
    root[3, 1] = np.nan
    with pytest.raises(InputError, match="root_translation.*frame 3"):
        m.replace(root_translation=root)
    rot = m.rotations.copy()
    rot[2, 5] *= 1.01
    with pytest.raises(InputError, match="rotations.*frame 2 joint 5 \\(r_knee\\)"):
        m.replace(rotations=rot)
    rot = m.rotations.copy()
    rot[0, 0] = np.diag([-1.0, 1.0, 1.0])
    with pytest.raises(InputError, match="rotations"):
        m.replace(rotations=rot)
    with pytest.raises(InputError, match="at least 2 frames"):
        Motion(np.zeros((1, 3)), np.tile(np.eye(3), (1, 22, 1, 1)), 30.0)


def test_save_load_round_trip_is_exact(tmp_path):
    identity = Identity(backend="smpl", betas=(0.5, -1.25), gender="female")
    m = random_motion(name="test clip", source_identity=identity)
    path = m.save(tmp_path / "sub" / "m.npz")
    back = Motion.load(path)
    assert np.array_equal(back.root_translation, m.root_translation)
    assert np.array_equal(back.rotations, m.rotations)
    assert back.fps == m.fps and back.name == m.name and back.source_identity == identity
    assert load_motion(path).name == "test clip"
    assert sorted(p.name for p in path.parent.iterdir()) == ["m.npz"]  # no temporary left


def test_anny_identity_round_trips(tmp_path):
    m = random_motion(source_identity=Identity.preset("adult-female"))
    assert Motion.load(m.save(tmp_path / "m.npz")).source_identity == Identity.preset("adult-female")


def test_malformed_files_fail_clearly(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        Motion.load(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    with pytest.raises(InputError, match="not a readable"):
        Motion.load(bad)
    m = random_motion()
    path = m.save(tmp_path / "m.npz")
    arrays = dict(np.load(path))
    arrays["version"] = np.array(99)
    np.savez(tmp_path / "v.npz", **arrays)
    with pytest.raises(InputError, match="version"):
        Motion.load(tmp_path / "v.npz")
    arrays = dict(np.load(path))
    del arrays["rotations"]
    np.savez(tmp_path / "r.npz", **arrays)
    with pytest.raises(InputError, match="rotations"):
        load_motion(tmp_path / "r.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(InputError, match="neither"):
        load_motion(tmp_path / "other.npz")
    with pytest.raises(InputError, match="deepmimic:<clip>"):
        load_motion("walk.fbx")
    with pytest.raises(InputError, match="BVH file .* does not exist"):
        load_motion(tmp_path / "walk.bvh")


def test_global_local_inverse_and_fk():
    m = random_motion()
    g = global_rotations(m.rotations)
    assert np.allclose(local_rotations(g), m.rotations, atol=1e-12)
    rest = np.random.default_rng(1).normal(size=(NUM_JOINTS, 3))
    pos = forward_kinematics(rest, m.root_translation, m.rotations)
    assert np.array_equal(pos[:, 0], m.root_translation)
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        bone = np.linalg.norm(pos[:, j] - pos[:, p], axis=-1)
        assert np.allclose(bone, np.linalg.norm(rest[j] - rest[p]))
    ident = m.replace(rotations=np.tile(np.eye(3), (12, 22, 1, 1)))
    assert np.allclose(ident.joint_positions(rest), rest - rest[0] + m.root_translation[:, None])


def test_mean_root_speed_uses_horizontal_motion_only():
    t = np.arange(31) / 30.0
    root = np.stack([1.5 * t, 0 * t, 0.9 + 0.2 * np.sin(t)], -1)
    m = Motion(root, np.tile(np.eye(3), (31, 22, 1, 1)), 30.0)
    assert np.isclose(mean_root_speed(m), 1.5)
