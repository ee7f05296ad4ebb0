"""The host side of a MuJoCo Warp batch: its jobs' inputs filled into an engine's staging slot.

``batch_inputs`` writes a batch's per-world model rows (its identities), controls, initial
states and step counts, and in reduced mode its ``FramePlan`` slots and reference frames, into
``tracking.warp.engine.Engine.staging`` buffers, which ``Engine.launch`` uploads.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from humos_sim.errors import InputError
from tracking.types import Job
from tracking.warp.engine import MODEL_PREFIX, Engine, fill_rows
from tracking.warp.reduction import FramePlan

# Host threads filling a batch's controls (ours): at most this many, each with at least
# _FILL_VALUES_PER_THREAD floats (~16 MB; smaller batches fill on the calling thread).
_FILL_THREADS = 8
_FILL_VALUES_PER_THREAD = 1 << 22


def batch_inputs(jobs: Sequence[Job], plans: Sequence[FramePlan] | None, idx: list[int], engine: Engine) -> int:
    """Fill the engine's staging slot with the batch of jobs ``idx``, padded to the engine's
    worlds with copies of its first job (float32; padding worlds record nothing). Returns the
    steps of its longest job."""
    nworld = engine.nworld
    padded = idx + [idx[0]] * (nworld - len(idx))
    models = list({id(jobs[i].model): jobs[i].model for i in padded}.values())  # distinct, in order
    index = {id(m): k for k, m in enumerate(models)}
    model_index = np.array([index[id(jobs[i].model)] for i in padded])
    for name in engine.fields:  # each world's identity rows of the batched model
        rows = engine.staging(MODEL_PREFIX + name)
        table = np.stack([np.asarray(getattr(m, name), dtype=np.float64) for m in models])
        rows[...] = table[model_index].reshape(rows.shape)
    template = jobs[idx[0]].model
    nq, nv = template.nq, template.nv
    control = engine.staging("control")
    qfrc = engine.staging("qfrc") if getattr(jobs[idx[0]], "qfrc_applied", None) is not None else None

    def fill(worlds: range) -> None:
        for w in worlds:
            fill_rows(control[w], jobs[padded[w]].control)
            if qfrc is not None:
                fill_rows(qfrc[w], getattr(jobs[padded[w]], "qfrc_applied"))  # a job type with applied forces

    # numpy's casting copies release the GIL: large batches fill on several host threads
    threads = min(_FILL_THREADS, os.cpu_count() or 1, max(1, control.size // _FILL_VALUES_PER_THREAD))
    if threads > 1:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(fill, [range(k, nworld, threads) for k in range(threads)]))
    else:
        fill(range(nworld))
    state0 = np.stack([jobs[i].state0 for i in padded])
    engine.staging("qpos_init")[:] = state0[:, 1:1 + nq]
    engine.staging("qvel_init")[:] = state0[:, 1 + nq:1 + nq + nv]
    nsteps = engine.staging("nsteps")
    nsteps[:len(idx)] = [jobs[i].nstep for i in idx]
    nsteps[len(idx):] = 0
    if plans is not None:
        _fill_plans(plans, idx, jobs, engine)
    return int(nsteps.max())


def _fill_plans(plans: Sequence[FramePlan], idx: list[int], jobs: Sequence[Job], engine: Engine) -> None:
    """The reduced-mode inputs of the staging slot: sum and frame slots, allowed floor contacts,
    reference frames, windows."""
    cum_slot, frame_slot = engine.staging("cum_slot"), engine.staging("frame_slot")
    allowed = engine.staging("touch_allowed")
    ref_qpos, window, coef = engine.staging("ref_qpos"), engine.staging("window"), engine.staging("window_coef")
    cum_slot.fill(-1)
    frame_slot.fill(-1)
    allowed.fill(0)
    ref_qpos.fill(0.0)
    ref_qpos[:, :, 3] = 1.0  # unit quaternions in unused rows
    window.fill(-1)  # an unused row's mean is 0
    coef.fill(0.0)
    for w, i in enumerate(idx):
        plan = plans[i]
        if plan.nstep != jobs[i].nstep:
            raise InputError(f"frame plan {i}: nstep {plan.nstep} differs from its job's {jobs[i].nstep}")
        ref_qpos[w, plan.frame_index] = plan.ref_qpos
        cum_slot[w, plan.edges] = np.arange(plan.edges.shape[0])
        frame_slot[w, plan.unique_steps] = np.arange(plan.unique_steps.shape[0])
        if plan.touch_allowed is not None:
            allowed[w, :plan.touch_allowed.shape[0]] = plan.touch_allowed
        window[w, :plan.window.shape[0]] = plan.window
        coef[w, :plan.window_coef.shape[0]] = plan.window_coef
