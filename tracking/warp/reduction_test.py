"""FramePlan's slots against the definitions of tracking.metrics (no device needed); the
Reduced outcomes and their evaluation are tested against the full path in backend_test."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import metrics as tm
from tracking.warp.reduction import FramePlan

NQ = 3  # any width: the plan only carries the reference configuration


def _plan(frame_steps, nstep: int) -> FramePlan:
    frame_steps = np.asarray(frame_steps)
    # the windows never read the layout, so none is built
    return FramePlan(frame_steps=frame_steps, layout=None,  # type: ignore[arg-type]
                     ref_qpos=np.zeros((len(frame_steps), NQ)), nstep=nstep)


@pytest.mark.parametrize(("frame_steps", "nstep"), [
    (np.arange(0, 201, 25), 200),         # regular frames, the last after the last step
    ([0, 0, 3, 7, 7, 9], 10),             # repeated frames (a clip resampled up), clipped windows
    ((np.arange(31) / 30.0012 / 0.002).round().astype(int), 500),  # DeepMimic's 30 fps on 2 ms steps
    ([5], 6),                             # one frame
])
def test_window_slots_reproduce_metrics_frame_means(frame_steps, nstep):
    """Combining the running sums and moments at the plan's slots with its coefficients, as
    the device does, gives tracking.metrics.frame_means (to rounding); the slots are the
    distinct frame steps and the two ends of the first and last window."""
    plan = _plan(frame_steps, nstep)
    values = np.random.default_rng(0).normal(size=(nstep, 4))
    zero = np.zeros((1, 4))
    sums = np.concatenate([zero, np.cumsum(values, axis=0)])[plan.edges]  # what the device stores
    moments = np.concatenate([zero, np.cumsum(np.arange(nstep)[:, None] * values, axis=0)])[plan.edges]
    device = tm.hat_means(sums[plan.window], moments[plan.window], plan.window_coef)
    np.testing.assert_allclose(device, tm.frame_means(values, plan.frame_steps), rtol=0, atol=1e-10)
    assert len(set(plan.edges) - set(np.clip(plan.frame_steps, 0, nstep))) <= 2  # + the mirrored ends
    assert len(plan.edges) == len(np.unique(plan.edges))


def test_frame_slots_cover_each_distinct_step_once():
    plan = _plan([4, 4, 1, 9, 1], 10)
    np.testing.assert_array_equal(plan.unique_steps, [1, 4, 9])
    np.testing.assert_array_equal(plan.unique_steps[plan.frame_index], plan.frame_steps)
    assert plan.shape_key == (10, 5)


def test_plans_share_read_only_windows_per_steps_and_length():
    """Plans of equal frame steps (in any integer dtype) and nstep share their cached windows,
    which no caller can change; the same steps in a longer run (the last window unclipped) have
    their own."""
    steps = np.arange(0, 201, 25)
    a, b = _plan(steps, 200), _plan(steps.astype(np.int32), 200)
    assert a.window_coef is b.window_coef and a.edges is b.edges
    with pytest.raises(ValueError, match="read-only"):
        a.window_coef[0, 0] = 1.0
    longer = _plan(steps, 230)
    assert longer.bounds[-1, 2] == 225 and a.bounds[-1, 2] == 200
    np.testing.assert_array_equal(longer.bounds[:-1], a.bounds[:-1])
