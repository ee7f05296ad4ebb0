"""Reference trajectories: grounding, slerp resampling, MuJoCo-convention velocities."""

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from humos_sim.data import load_motion
from humos_sim.data.preprocess import frame_heights, interpolate
from humos_sim.errors import InputError
from mjcf.convert import rotations_to_qpos
from mjcf.humanoid import compile_humanoid
from tracking.reference import (
    build_reference,
    euler_from_matrix,
    euler_from_quaternion,
    hold_pose,
    interpolate_qpos,
    lowest_vertex_height,
    lowest_vertex_heights,
    qpos_velocity,
    reference_from,
    repeat_cycles,
    without_step_velocity,
)

DT = 0.002


@pytest.fixture(scope="module")
def walk():
    return load_motion("deepmimic:walk")


def test_lowest_vertex_equals_posed_mesh(adult_male_body, walk):
    """The z-row skinning and the pruned search give Body.pose's lowest vertex exactly."""
    for motion in (walk, load_motion("deepmimic:roll")):
        torch_lowest, _ = frame_heights(motion, adult_male_body)
        fast = lowest_vertex_heights(adult_male_body, motion.root_translation, motion.rotations)
        assert np.abs(fast - torch_lowest).max() < 1e-9
        assert abs(lowest_vertex_height(adult_male_body, motion.root_translation, motion.rotations)
                   - torch_lowest.min()) < 1e-9


def test_euler_matches_scipy():
    rotation = Rotation.random(500, random_state=1)
    rot = rotation.as_matrix()
    xyzw = rotation.as_quat()
    quat = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    for order in ("XYZ", "YZX", "ZYX"):
        expected = rotation.as_euler(order)
        assert np.abs(euler_from_matrix(rot, order) - expected).max() < 1e-12
        assert np.abs(euler_from_quaternion(quat, order) - expected).max() < 1e-12


@pytest.mark.parametrize("clip", ["walk", "backflip"])
def test_interpolate_qpos_is_slerp(clip):
    """Per-joint slerp + hinge angles, as mjcf.convert of preprocess.interpolate (to rounding)."""
    motion = load_motion(f"deepmimic:{clip}")
    times = np.minimum(np.arange(int(motion.duration / DT) + 1) * DT, motion.duration)
    fast = interpolate_qpos(motion, times)
    root, rot = interpolate(motion.times, motion.root_translation, motion.rotations, times)
    slow = rotations_to_qpos(root, rot)
    sign = np.sign(np.sum(fast[:, 3:7] * slow[:, 3:7], axis=1))[:, None]
    assert np.abs(fast[:, :3] - slow[:, :3]).max() < 1e-12
    assert np.abs(fast[:, 3:7] - sign * slow[:, 3:7]).max() < 1e-12
    assert np.abs(fast[:, 7:] - slow[:, 7:]).max() < 1e-9


def test_velocity_follows_mujoco_free_joint_convention(adult_male_body):
    """qvel[3:6] is the body-frame angular velocity: integrating it with mj_integratePos from
    qpos[t] reaches qpos[t+1] (constant body rate, so the finite difference is exact)."""
    _, model = compile_humanoid(adult_male_body)
    h, n = 0.01, 20
    omega_body = np.array([0.3, -1.2, 2.0])
    rot = Rotation.from_euler("z", 0.4) * Rotation.from_rotvec(np.outer(np.arange(n) * h, omega_body))
    qpos = np.zeros((n, model.nq))
    qpos[:, :3] = np.outer(np.arange(n) * h, [1.0, 0.5, 0.0])
    xyzw = rot.as_quat()
    qpos[:, 3:7] = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    qpos[:, 7:] = np.outer(np.arange(n) * h, np.linspace(-1, 1, model.nq - 7))
    qvel = qpos_velocity(qpos, h)
    assert np.abs(qvel[:, 3:6] - omega_body).max() < 1e-9
    assert np.abs(qvel[:, :3] - [1.0, 0.5, 0.0]).max() < 1e-9
    q = qpos[5].copy()
    mujoco.mj_integratePos(model, q, qvel[5], h)
    assert np.abs(q - qpos[6]).max() < 1e-9


def test_reference_grounded_and_starts_on_first_frame(adult_male_body, walk):
    ref = build_reference(walk, adult_male_body, DT)
    assert ref.nstep == int(round(walk.duration / DT))
    assert ref.qpos.shape == (ref.nstep + 1, 70) and ref.qvel.shape == (ref.nstep + 1, 69)
    assert ref.frame_steps[0] == 0 and ref.frame_steps[-1] == ref.nstep
    assert np.array_equal(ref.qpos[0, :3], walk.root_translation[0] + [0, 0, ref.ground_offset])
    grounded = walk.root_translation + [0, 0, ref.ground_offset]
    assert abs(lowest_vertex_heights(adult_male_body, grounded, walk.rotations).min()) < 1e-9
    assert np.abs(ref.qvel[0] - ref.frame_qvel[0]).max() == 0
    assert np.isfinite(ref.frame_qacc).all()
    fields = without_step_velocity(ref)
    assert "qvel" not in fields and np.array_equal(reference_from(fields).qvel, ref.qvel)
    with pytest.raises(InputError, match="dt"):
        build_reference(walk, adult_male_body, 0.1)


def test_hold_and_repeat(walk):
    held = hold_pose(walk, 2.0, frame=5)
    assert held.num_frames == int(round(2.0 * walk.fps)) + 1
    assert np.array_equal(held.rotations[-1], walk.rotations[5])
    three = repeat_cycles(walk, 3)
    t = walk.num_frames
    assert three.num_frames == 3 * t - 2
    # the second cycle starts where the first ended and moves on by the same displacement
    step = walk.root_translation[-1, :2] - walk.root_translation[0, :2]
    assert np.abs(three.root_translation[t - 1] - walk.root_translation[-1]).max() < 1e-12
    assert np.linalg.norm(three.root_translation[2 * t - 2, :2] - three.root_translation[t - 1, :2]) == pytest.approx(
        np.linalg.norm(step), abs=1e-9)
    assert np.abs(three.rotations[t:, 1:] - np.concatenate([walk.rotations[1:, 1:]] * 2)).max() < 1e-12
    with pytest.raises(InputError):
        repeat_cycles(walk, 0)
