"""Each corruption changes exactly what it claims, and bad specs are clear errors."""

import math

import numpy as np
import pytest
import torch

from eval.corruptions import CORRUPTIONS, parse_corruption, severities
from humos_sim.data import load_motion
from humos_sim.data.motion import forward_kinematics
from humos_sim.data.preprocess import heading_angle, resample
from humos_sim.data.rotations import geodesic_angle, rot_z
from humos_sim.errors import InputError


@pytest.fixture(scope="module")
def walk():
    return resample(load_motion("deepmimic:walk"), 20)


def _vertices(body, motion):
    with torch.no_grad():
        return body.pose(torch.tensor(motion.root_translation), torch.tensor(motion.rotations)).vertices.numpy()


@pytest.mark.parametrize("name, sign", [("float", 1.0), ("sink", -1.0)])
def test_float_and_sink_move_every_vertex_vertically(adult_male_body, walk, name, sign):
    before = _vertices(adult_male_body, walk)
    after = _vertices(adult_male_body, parse_corruption(f"{name}:0.05").apply(walk))
    assert np.allclose(after - before, [0.0, 0.0, sign * 0.05], atol=1e-9)


def test_speed_plays_faster_at_the_same_rate(walk):
    fast = parse_corruption("speed:2").apply(walk)
    assert fast.fps == walk.fps
    assert fast.duration == pytest.approx(walk.duration / 2.0, abs=1.0 / walk.fps)
    n = fast.num_frames
    assert np.allclose(fast.root_translation, walk.root_translation[: 2 * n : 2])
    assert np.allclose(fast.rotations, walk.rotations[: 2 * n : 2])


def test_skate_drifts_the_whole_body_forwards_at_the_speed(walk):
    rest = np.zeros((22, 3)) + np.arange(22)[:, None] * 0.01
    out = parse_corruption("skate:0.3").apply(walk)
    drift = forward_kinematics(rest, out.root_translation, out.rotations) - forward_kinematics(
        rest, walk.root_translation, walk.rotations)
    forward = rot_z(heading_angle(walk.rotations[0, 0])) @ np.array([0.0, -1.0, 0.0])
    assert np.allclose(drift, walk.times[:, None, None] * 0.3 * forward, atol=1e-12)
    assert np.array_equal(out.rotations, walk.rotations)


def test_jitter_is_seeded_noise_of_the_stated_rms_angle(walk):
    spec = parse_corruption("jitter:3")
    a, b, c = spec.apply(walk, seed=1), spec.apply(walk, seed=1), spec.apply(walk, seed=2)
    assert np.array_equal(a.rotations, b.rotations) and not np.allclose(a.rotations, c.rotations)
    angle = geodesic_angle(walk.rotations, a.rotations)
    assert math.degrees(np.sqrt((angle**2).mean())) == pytest.approx(3.0, rel=0.1)
    assert np.array_equal(a.root_translation, walk.root_translation)


def test_teleport_moves_the_root_of_one_frame_only(walk):
    out = parse_corruption("teleport:0.3").apply(walk)
    moved = np.linalg.norm(out.root_translation - walk.root_translation, axis=-1)
    assert np.flatnonzero(moved).tolist() == [walk.num_frames // 2]
    assert moved.max() == pytest.approx(0.3)
    assert out.root_translation[walk.num_frames // 2, 2] == walk.root_translation[walk.num_frames // 2, 2]


def test_lean_tilts_the_whole_body_about_the_point_under_the_pelvis(walk):
    rest = np.random.default_rng(0).normal(0.0, 0.3, (22, 3))
    out = parse_corruption("lean:10").apply(walk)
    before = forward_kinematics(rest, walk.root_translation, walk.rotations)
    after = forward_kinematics(rest, out.root_translation, out.rotations)
    pivot = (walk.root_translation * [1.0, 1.0, 0.0])[:, None]
    # rigid per frame about the pivot: distances to it and between joints are kept ...
    assert np.allclose(np.linalg.norm(after - pivot, axis=-1), np.linalg.norm(before - pivot, axis=-1))
    # ... by one rotation of 10 degrees for all frames, about a horizontal axis across the heading
    tilt = out.rotations[:, 0] @ np.swapaxes(walk.rotations[:, 0], -1, -2)
    assert np.allclose(tilt, tilt[0], atol=1e-12)
    assert np.degrees(geodesic_angle(np.eye(3), tilt[0])) == pytest.approx(10.0)
    forward = rot_z(heading_angle(walk.rotations[0, 0])) @ np.array([0.0, -1.0, 0.0])
    assert ((out.root_translation - walk.root_translation)[:, :2] @ forward[:2] > 0).all()


def test_every_corruption_has_a_mild_and_a_moderate_severity():
    for name in CORRUPTIONS:
        mild, moderate = severities(name)
        assert parse_corruption(mild.spec) == mild and 0 < mild.value < moderate.value


@pytest.mark.parametrize("spec, message", [
    ("float", "expected NAME:VALUE"), ("warp:1", "expected NAME:VALUE"), ("float:abc", "must be a number"),
    ("float:-0.1", "must lie in"), ("speed:0.5", "must lie in"), ("jitter:nan", "must lie in"),
])
def test_bad_specs_are_clear_errors(spec, message):
    with pytest.raises(InputError, match=message):
        parse_corruption(spec)


def test_speed_that_leaves_too_few_frames_is_an_error(walk):
    short = walk.replace(root_translation=walk.root_translation[:4], rotations=walk.rotations[:4])
    with pytest.raises(InputError, match="fewer than 3 frames"):
        parse_corruption("speed:4").apply(short)
