"""Simulation metrics: floor wrench and CoP from the sensors, windows, divergence detection."""

import mujoco
import numpy as np
import pytest

from humos_sim.constants import GRAVITY
from tracking.controller import TrackConfig, build_model
from tracking.metrics import (
    center_of_pressure,
    find_divergence,
    frame_means,
    ground_wrench,
    percentile,
    replay_warnings,
)


@pytest.fixture(scope="module")
def standing(adult_male_body):
    """The unassisted humanoid after 0.3 s standing in the rest pose (feet on the floor)."""
    model, layout = build_model(adult_male_body, TrackConfig())
    data = mujoco.MjData(model)
    for _ in range(150):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    return model, layout, data


def _manual_wrench(model, data):
    """Net floor force on the body and torque about the origin from mj_contactForce."""
    force, torque = np.zeros(3), np.zeros(3)
    for i in range(data.ncon):
        c = data.contact[i]
        if model.geom(c.geom1).name != "floor" and model.geom(c.geom2).name != "floor":
            continue
        local = np.zeros(6)
        mujoco.mj_contactForce(model, data, i, local)
        frame = c.frame.reshape(3, 3)  # rows: normal (frame[0:3]), tangents
        sign = 1.0 if model.geom(c.geom1).name == "floor" else -1.0  # force on geom2 from geom1
        f = sign * frame.T @ local[:3]
        force += f
        torque += np.cross(c.pos, f) + sign * frame.T @ local[3:]
    return force, torque


def test_floor_wrench_sensor_equals_contact_forces(standing):
    model, layout, data = standing
    force, torque = ground_wrench(data.sensordata[None], layout)
    ref_force, ref_torque = _manual_wrench(model, data)
    assert force[0, 2] > 0.5 * layout.mass * GRAVITY  # the floor carries the body
    assert np.abs(force[0] - ref_force).max() < 1e-6 * layout.mass * GRAVITY
    assert np.abs(torque[0] - ref_torque).max() < 1e-6 * layout.mass * GRAVITY
    cop = center_of_pressure(force, torque, 1.0)[0]
    # the CoP lies between the feet, under the body
    feet = data.xpos[[model.body(n).id for n in ("l_ankle", "r_ankle", "l_foot", "r_foot")]]
    assert feet[:, 0].min() - 0.05 < cop[0] < feet[:, 0].max() + 0.05
    assert feet[:, 1].min() - 0.15 < cop[1] < feet[:, 1].max() + 0.15


def test_center_of_pressure_formula():
    """A single vertical force at (px, py, 0): its CoP is that point; no support -> NaN."""
    p = np.array([0.3, -0.2, 0.0])
    f = np.array([[5.0, -3.0, 700.0], [0.0, 0.0, 0.5]])
    torque = np.cross(p, f)
    cop = center_of_pressure(f, torque, 1.0)
    assert np.allclose(cop[0], p[:2]) and np.isnan(cop[1]).all()


def _direct_frame_means(values: np.ndarray, frame_steps) -> np.ndarray:
    """frame_windows' definition, one weight per step: hats between the neighbouring distinct
    frame steps (mirrored at the ends, clipped to the run)."""
    n = len(values)
    unique = np.unique(np.clip(frame_steps, 0, n))
    out = []
    for c in np.clip(frame_steps, 0, n):
        k = int(np.searchsorted(unique, c))
        before = unique[k - 1] if k > 0 else c - (unique[1] - c if len(unique) > 1 else 1)
        after = unique[k + 1] if k + 1 < len(unique) else c + (c - unique[k - 1] if len(unique) > 1 else 1)
        j = np.arange(n)
        w = np.where(j < c, (j - before) / (c - before), (after - j) / (after - c) if after > c else 0.0)
        w = np.clip(np.where((j >= before) & (j < after), w, 0.0), 0.0, None)
        if w.sum() == 0:
            w = (j == n - 1).astype(float)  # no weight: the last step
        out.append((w[:, None] * values).sum(0) / w.sum())
    return np.array(out)


@pytest.mark.parametrize(("frame_steps", "nstep"), [
    ([0, 5, 9, 10], 10),                       # irregular, the last frame after the last step
    (np.arange(11), 10),                       # frames every step
    ([0, 0, 3, 7, 7, 9], 10),                  # repeated frames (a clip resampled up)
    ((np.arange(31) / 30.0012 / 0.002).round().astype(int), 500),  # DeepMimic's 30 fps on 2 ms steps
    ([4], 10),                                 # one frame
])
def test_frame_means_are_hat_weighted(frame_steps, nstep):
    values = np.random.default_rng(0).normal(size=(nstep, 2))
    np.testing.assert_allclose(frame_means(values, np.asarray(frame_steps)),
                               _direct_frame_means(values, np.asarray(frame_steps)), rtol=0, atol=1e-10)


def test_frame_means_keep_a_linear_signal():
    """Within the run a hat window is symmetric about a regular frame, so a linear signal keeps
    its value there; at the ends it weighs what remains."""
    values = np.arange(10.0)[:, None]
    means = frame_means(values, np.array([0, 2, 4, 6, 8, 10]))[:, 0]
    assert np.allclose(means[1:5], [2, 4, 6, 8]) and np.isclose(means[0], 1 / 3) and np.isclose(means[5], 9.0)


def test_frame_means_of_accelerations_are_the_second_difference():
    """Semi-implicit Euler (MuJoCo's): the frame mean of the per-step accelerations equals the
    second central difference of the positions at frames h steps apart, to rounding, the
    identity the cross-check's point E rests on."""
    dt, h, nstep = 0.002, 25, 500
    acc = np.random.default_rng(0).normal(size=nstep)
    vel, pos = np.zeros(nstep + 1), np.zeros(nstep + 1)
    for k in range(nstep):
        vel[k + 1] = vel[k] + dt * acc[k]
        pos[k + 1] = pos[k] + dt * vel[k + 1]
    frames = np.arange(0, nstep + 1, h)
    centre = frames[1:-1]
    second = (pos[centre + h] - 2 * pos[centre] + pos[centre - h]) / (h * dt) ** 2
    np.testing.assert_allclose(frame_means(acc[:, None], frames)[1:-1, 0], second, rtol=0, atol=1e-9)


def test_find_divergence():
    dt = 0.002
    time = (np.arange(10) + 1) * dt
    qpos, qvel = np.zeros((10, 3)), np.zeros((10, 2))
    assert find_divergence(time, qpos, qvel, dt, 1e3) == (None, "")
    stalled = time.copy()
    stalled[6:] = stalled[5]  # a warning in step 5 stops the rollout: later states repeat
    assert find_divergence(stalled, qpos, qvel, dt, 1e3)[0] == 5
    reset = time.copy()
    reset[4:] = dt  # MuJoCo reset the simulation in step 4 (time back to 0, then one step)
    assert find_divergence(reset, qpos, qvel, dt, 1e3)[0] == 4
    fast = qvel.copy()
    fast[4, 1] = 2e3
    index, reason = find_divergence(time, qpos, fast, dt, 1e3)
    assert index == 4 and "speed" in reason
    bad = qpos.copy()
    bad[3, 0] = np.nan
    assert find_divergence(time, bad, fast, dt, 1e3) == (3, "non-finite state")


def test_replay_names_mujoco_warnings(standing, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends warnings to MUJOCO_LOG.TXT in the cwd
    model, _, data = standing
    state = np.empty(mujoco.mj_stateSize(model, int(mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    data.qvel[10] = 1e11  # beyond mjMAXVAL: mjWARN_BADQVEL
    mujoco.mj_getState(model, data, state, int(mujoco.mjtState.mjSTATE_FULLPHYSICS))
    names = replay_warnings(model, state, data.ctrl.copy(), int(mujoco.mjtState.mjSTATE_CTRL))
    assert "mjWARN_BADQVEL" in names


@pytest.mark.parametrize("q", [0.0, 50.0, 95.0, 100.0])
def test_percentile_equals_numpy(q):
    rng = np.random.default_rng(3)
    for size in (1, 2, 7, 1000):
        values = rng.standard_normal(size) ** 2
        assert abs(percentile(values, q) - np.percentile(values, q)) <= 1e-12 * max(1.0, abs(values).max())
    assert percentile(np.zeros(5), q) == 0.0
    rows = rng.standard_normal((4, 3, 50))
    np.testing.assert_allclose(percentile(rows, q), np.percentile(rows, q, axis=-1), rtol=0, atol=1e-12)
