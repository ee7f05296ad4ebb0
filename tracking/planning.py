"""Grouping items into calls and batches: equal model sizes, similar lengths, bounded memory.

``plan_calls`` takes one (signature, nstep, bytes per step) size per item and returns lists of
item indices; the CPU backend groups its rollout calls with it, and every backend plans the
batches ``Tracker.track`` prepares and simulates at a time with it (``Backend.plan_batches``,
each with its own bytes per step and limits).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco

from tracking.types import Job

MAX_PAD_RATIO = 1.25  # rollouts of one call share nstep: pad at most 25 % (our choice)
MAX_CALL_BYTES = 256 * 2**20  # state + sensor output of one rollout call (bounds memory; our choice)

Size = tuple[tuple, int, int]
"""(model signature, nstep, bytes per step) of one item."""


def model_signature(model: mujoco.MjModel, spec: int) -> tuple:
    """What rollouts of one call must share: model sizes and the control layout."""
    return (model.nq, model.nv, model.nu, model.nmocap, model.nsensordata, int(spec))


def mujoco_state_size(model: mujoco.MjModel) -> int:
    """Length of an mjSTATE_FULLPHYSICS vector of ``model``."""
    return mujoco.mj_stateSize(model, int(mujoco.mjtState.mjSTATE_FULLPHYSICS))


def job_size(job: Job) -> Size:
    """(signature, nstep, output bytes per step) of a job, for ``plan_calls``."""
    row = job.state0.size + job.model.nsensordata
    return model_signature(job.model, job.control_spec), job.nstep, 8 * row


def plan_calls(sizes: Sequence[Size], max_items: int | None = None, max_pad_ratio: float = MAX_PAD_RATIO,
               max_bytes: int = MAX_CALL_BYTES) -> list[list[int]]:
    """Group items, given as (signature, nstep, bytes per step), into rollout calls: equal
    signatures, lengths within ``max_pad_ratio`` of each other (shorter ones are padded), at most
    ``max_items`` items and ``max_bytes`` of output per call. Returns lists of item indices."""
    calls: list[list[int]] = []
    order = sorted(range(len(sizes)), key=lambda i: (sizes[i][0], sizes[i][1]))
    for i in order:
        signature, nstep, row = sizes[i]
        if calls:
            last = calls[-1]
            first_signature, first_nstep, _ = sizes[last[0]]
            fits = (first_signature == signature and nstep <= max_pad_ratio * first_nstep
                    and row * nstep * (len(last) + 1) <= max_bytes
                    and (max_items is None or len(last) < max_items))
            if fits:
                last.append(i)
                continue
        calls.append([i])
    return calls
