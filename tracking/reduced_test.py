"""FramePlan's slots against the definitions of tracking.metrics (no device needed); the
Reduced outcomes and their evaluation are tested against the full path in warp_backend_test."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import metrics as tm
from tracking.reduced import FramePlan

NQ = 3  # any width: the plan only carries the reference configuration


def _plan(frame_steps, span: int, nstep: int) -> FramePlan:
    frame_steps = np.asarray(frame_steps)
    return FramePlan(frame_steps=frame_steps, span=span, layout=None,
                     ref_qpos=np.zeros((len(frame_steps), NQ)), nstep=nstep)


@pytest.mark.parametrize(("frame_steps", "span", "nstep"), [
    (np.arange(0, 201, 25), 25, 200),     # regular frames, the last after the last step
    ([0, 0, 3, 7, 7, 9], 2, 10),          # repeated frames (a clip resampled up), clipped windows
    ([5], 1, 6),                          # one frame, window of one step
])
def test_window_slots_reproduce_metrics_frame_means(frame_steps, span, nstep):
    """Combining the running sums and moments at the plan's slots with its coefficients, as
    the device does, gives tracking.metrics.frame_means (to rounding)."""
    plan = _plan(frame_steps, span, nstep)
    values = np.random.default_rng(0).normal(size=(nstep, 4))
    zero = np.zeros((1, 4))
    sums = np.concatenate([zero, np.cumsum(values, axis=0)])[plan.edges]  # what the device stores
    moments = np.concatenate([zero, np.cumsum(np.arange(nstep)[:, None] * values, axis=0)])[plan.edges]
    device = tm.triangle_means(sums[plan.window], moments[plan.window], plan.window_coef)
    np.testing.assert_allclose(device, tm.frame_means(values, plan.frame_steps, span), rtol=0, atol=1e-12)
    assert np.all(plan.window_coef[:, 2] > 0)
    assert len(plan.edges) == len(np.unique(plan.edges)) <= 3 * len(plan.frame_steps)


def test_regular_frames_share_their_window_edges():
    """Frames every ``span`` steps: each window's ends are its neighbours' centres, so the device
    keeps sums at the F frame steps and the run's ends only (memory per world)."""
    plan = _plan(np.arange(25, 476, 25), 25, 500)
    assert set(plan.edges) == set(plan.frame_steps) | {0, 500}


def test_frame_slots_cover_each_distinct_step_once():
    plan = _plan([4, 4, 1, 9, 1], 1, 10)
    np.testing.assert_array_equal(plan.unique_steps, [1, 4, 9])
    np.testing.assert_array_equal(plan.unique_steps[plan.frame_index], plan.frame_steps)
    assert plan.shape_key == (10, 5)
