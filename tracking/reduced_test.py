"""FramePlan's slots against the definitions of tracking.metrics (no device needed); the
Reduced outcomes and their evaluation are tested against the full path in warp_backend_test."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import metrics as tm
from tracking.reduced import FramePlan

NQ = 3  # any width: the plan only carries the reference configuration


def _plan(frame_steps, half: int, nstep: int) -> FramePlan:
    frame_steps = np.asarray(frame_steps)
    return FramePlan(frame_steps=frame_steps, half=half, layout=None,
                     ref_qpos=np.zeros((len(frame_steps), NQ)), nstep=nstep)


@pytest.mark.parametrize(("frame_steps", "half", "nstep"), [
    (np.arange(0, 201, 25), 12, 201),     # regular frames, windows touching both ends
    ([0, 0, 3, 7, 7, 9], 2, 10),          # repeated frames (a clip resampled up), clipped windows
    ([5], 0, 6),                          # one frame, window of one step
])
def test_window_slots_reproduce_metrics_window_means(frame_steps, half, nstep):
    """Differencing the running sums at the plan's edges and dividing by its step counts, as
    the device does, gives tracking.metrics.window_means exactly (to rounding)."""
    plan = _plan(frame_steps, half, nstep)
    values = np.random.default_rng(0).normal(size=(nstep, 4))
    cums = np.concatenate([np.zeros((1, 4)), np.cumsum(values, axis=0)])
    at_edges = cums[plan.edges]  # what the device stores: the sum of the steps before each edge
    lo, hi, count = plan.window.T
    device = (at_edges[hi] - at_edges[lo]) / count[:, None]
    np.testing.assert_allclose(device, tm.window_means(values, plan.frame_steps, half), rtol=0, atol=1e-12)
    assert np.all(count >= 1)
    assert len(plan.edges) == len(np.unique(plan.edges)) <= 2 * len(plan.frame_steps)


def test_frame_slots_cover_each_distinct_step_once():
    plan = _plan([4, 4, 1, 9, 1], 1, 10)
    np.testing.assert_array_equal(plan.unique_steps, [1, 4, 9])
    np.testing.assert_array_equal(plan.unique_steps[plan.frame_index], plan.frame_steps)
    assert plan.shape_key == (10, 5)
