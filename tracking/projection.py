"""Physics projection: a training-free sampling controller for unassisted tracking.

Open-loop PD tracking (``tracking.controller``) falls after about a second on most clips, real
mocap included, so its verdict does not separate plausible from implausible motion. Projection
searches, for the same humanoid, actuators, torque limits and timestep (``TrackConfig`` with
``assist=False``), offsets to the PD targets that keep the body on the reference: the
projected motion is the closest motion (under the cost below) this body can actually perform.

Method (receding-horizon annealed MPPI, docs/projection.md): the offsets live on control knots
every ``knot_s`` seconds and are linearly interpolated per physics step, added to the open-loop
controls ``control_sequence`` (PD targets, plus the inverse-dynamics feed-forward when on). Each
planning step looks ``horizon_s`` ahead from the committed state: ``iterations`` rounds of
``samples`` Gaussian offsets around the current mean (sample 0 is the mean itself; sigma per
joint group, shrinking by ``sigma_decay`` per round), rolled out in one batch by the backend
(``run(jobs) -> trajectories``), scored, and the mean replaced by the softmax-weighted mean of the
best ``elite_fraction``. Where every sample so far fell inside the horizon, up to
``rescue_rounds`` more rounds search with sigma widened by ``rescue_scale``. Then the first knot
interval is committed and the plan shifts by one knot (warm start). Committed pieces are
stepped on the committed ``MjData`` itself (its ``qacc_warmstart`` included), so on CPU they
are bit-exactly one open-loop rollout of the final controls from the clip's initial state: the
result is that rollout's ``TrackResult``, computed by ``Tracker.run``, the same path ``track``
takes (metrics identical by construction). Once the committed body falls the search stops, or,
with ``backtracks`` left, drops the last pieces and searches them again with wider samples
(``backtrack_s``, ``backtrack_scale``; SAMCON's backtracking), keeping the attempt that got
furthest.

Cost of a sample (per evaluated step every ``cost_every_steps``, averaged over the horizon, the
last one counted ``1 + terminal_weight`` times):
(mean joint position error / ``joint_scale_m``)^2 + (CoM error / ``com_scale_m``)^2 + (root position
error / ``root_scale_m``)^2 (CoM and root: the vertical component times ``vertical_weight``) +
(root orientation error / ``orientation_scale_rad``)^2 + ``hinge_weight`` (RMS hinge error /
``hinge_scale_rad``)^2, plus ``effort_weight`` times the mean squared offset in units of the first
round's sigma, plus ``fall_cost`` for a non-foot floor
contact that counts (``TrackConfig.contact_rule``) or a mean joint error above
``TrackConfig.fall_error_m`` (track's own fall rules; times 1 + ``fall_time_weight`` times the
share of the horizon left after the first fall), and
``fall_cost`` squared for a non-finite state (divergence).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from humos_sim.data import load_motion
from humos_sim.data.motion import forward_kinematics, global_rotations
from humos_sim.errors import InputError
from humos_sim.skeleton import NUM_JOINTS, PARENTS
from mjcf.convert import qpos_to_rotations
from tracking.backend import Backend
from tracking.controller import TrackConfig, forbidden_touches
from tracking.mujoco_backend import MujocoBackend
from tracking.projection_config import Plan, ProjectionConfig, joint_sigma
from tracking.projection_result import ProjectionResult
from tracking.tracker import Tracker
from tracking.types import Job, Prepared, recorded_steps


# ---- data in: kinematics of the cost -------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Kinematics:
    """Batched forward kinematics of one humanoid from qpos: SMPL joints and whole-body CoM."""

    rest_joints: np.ndarray
    """(22, 3) world joint positions at rest (qpos of zeros, pelvis at the origin)."""
    com_offset: np.ndarray
    """(22, 3) each segment's CoM relative to its joint, at rest."""
    mass: np.ndarray
    """(22,) segment masses (kg)."""

    @classmethod
    def of(cls, model, body_ids: np.ndarray) -> "Kinematics":
        offsets = model.body_pos[body_ids]
        rest = np.zeros((NUM_JOINTS, 3))
        for j in range(1, NUM_JOINTS):  # parents come first in SMPL order
            rest[j] = rest[PARENTS[j]] + offsets[j]
        return cls(rest, model.body_ipos[body_ids].copy(), model.body_mass[body_ids].copy())

    def __call__(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """qpos (..., nq) -> joint positions (..., 22, 3) and CoM (..., 3), world frame (m)."""
        lead = qpos.shape[:-1]
        root, rot = qpos_to_rotations(qpos.reshape(-1, qpos.shape[-1]))
        joints = forward_kinematics(self.rest_joints, root, rot)
        seg = joints + np.einsum("njab,jb->nja", global_rotations(rot), self.com_offset)
        com = np.einsum("nja,j->na", seg, self.mass) / self.mass.sum()
        return joints.reshape(lead + (NUM_JOINTS, 3)), com.reshape(lead + (3,))


def knot_grid(nstep: int, knot_steps: int) -> np.ndarray:
    """Physics step of every knot: 0, K, 2K, ... and the clip's last step (nknot,)."""
    grid = np.arange(0, nstep, knot_steps)
    return np.append(grid, nstep)


def interpolate_knots(values: np.ndarray, grid: np.ndarray, first: int, last: int) -> np.ndarray:
    """Per-step values (..., last - first, D) linear between knot values (..., len(grid), D) at
    steps ``grid``, for steps [first, last) inside the grid."""
    steps = np.arange(first, last)
    seg = np.searchsorted(grid, steps, side="right") - 1
    frac = (steps - grid[seg]) / (grid[seg + 1] - grid[seg])
    return values[..., seg, :] * (1 - frac)[:, None] + values[..., seg + 1, :] * frac[:, None]


# ---- the search -----------------------------------------------------------------------------------
class _Clip:
    """The search state of one clip: its committed simulation, knots and plan mean."""

    def __init__(self, prepared: Prepared, config: ProjectionConfig, track: TrackConfig, sigma: np.ndarray):
        if prepared.job is None:
            raise InputError(f"{prepared.motion_name!r}: no controls to search (the reference is not finite)")
        self.p = prepared
        self.job: Job = prepared.job
        model, ref, job = prepared.model, prepared.reference, prepared.job
        self.dt = ref.dt
        k = int(round(config.knot_s / ref.dt))
        if k < 1:
            raise InputError(f"option 'knot_s': expected at least one physics step ({ref.dt:g} s), "
                             f"got {config.knot_s:g} s")
        if ref.nstep < k:
            raise InputError(f"option 'knot_s': expected at most the clip's length {ref.duration:g} s "
                             f"({prepared.motion_name!r}), got {config.knot_s:g} s")
        self.grid = knot_grid(ref.nstep, k)
        self.horizon = int(round(config.horizon_s / config.knot_s))
        self.offsets = np.zeros((len(self.grid), job.control.shape[1]))
        self.control = job.control.copy()
        self.mean = np.zeros((self.horizon, job.control.shape[1]))
        self.knot = 0
        self.rng = np.random.default_rng(config.seed)
        self.kin = Kinematics.of(model, prepared.layout.body_ids)
        self.ref_joints, self.ref_com = self.kin(ref.qpos)
        self.data = mujoco.MjData(model)  # the committed simulation
        mujoco.mj_resetData(model, self.data)  # zero qacc_warmstart, as mujoco.rollout starts
        mujoco.mj_setState(model, self.data, job.state0, int(mujoco.mjtState.mjSTATE_FULLPHYSICS))
        self.states = [job.state0.copy()]
        # per committed knot, what a backtrack restores: the plan mean and the MjData's whole
        # integration state (qacc_warmstart included: the replay stays bit-exact)
        self.means = [self.mean.copy()]
        self.integration = [self._integration_state()]
        self.backtrack_knots = int(np.ceil(config.backtrack_s / config.knot_s - 1e-9))
        self.max_backtracks = config.backtracks
        self.backtracks = 0  # made so far
        self.furthest: tuple | None = None  # (stopped step, states, control, offsets) of the best fallen attempt
        self.reported = 0  # the furthest knot reported to ``progress``
        self.redo_until = 0  # planning steps before this knot are searched again after a backtrack
        self.sigma = sigma
        self.track = track
        self.rollouts = 0
        self.steps = 0
        self.wall = 0.0
        self.stopped: int | None = None
        self.best = np.inf  # lowest sample cost of the current planning step
        self.fall_cost = config.fall_cost

    @property
    def done(self) -> bool:
        return self.knot >= len(self.grid) - 1 or self.stopped is not None

    def window(self) -> tuple[int, int, int]:
        """(knots ahead h, first step, last step) of the current planning window."""
        h = min(self.horizon, len(self.grid) - 1 - self.knot)
        return h, int(self.grid[self.knot]), int(self.grid[self.knot + h])

    def candidates(self, scale: float, config: ProjectionConfig) -> np.ndarray:
        """``samples`` knot sequences around the mean, sigma times ``scale`` (and times
        ``backtrack_scale`` on the pieces searched again after a backtrack; sample 0: the mean)."""
        h = self.window()[0]
        noise = self.rng.standard_normal((config.samples, h, self.mean.shape[1]))
        noise *= self.sigma * scale * (config.backtrack_scale if self.knot < self.redo_until else 1.0)
        noise[0] = 0.0
        return self.mean[None, :h] + noise

    def jobs(self, cand: np.ndarray) -> list[Job]:
        """The candidates' rollouts over the planning window, from the committed state."""
        h, first, last = self.window()
        model, state = self.p.model, self.states[-1]
        knots = np.concatenate([np.broadcast_to(self.offsets[self.knot], (len(cand), 1, cand.shape[2])), cand], 1)
        offsets = interpolate_knots(knots, self.grid[self.knot:self.knot + h + 1], first, last)
        control = self.job.control[first:last][None] + offsets
        self.rollouts += len(cand)
        self.steps += len(cand) * (last - first)
        return [Job(model, state, c, self.job.control_spec) for c in control]

    def cost(self, trajectories: Sequence, cand: np.ndarray, config: ProjectionConfig) -> np.ndarray:
        model, ref = self.p.model, self.p.reference
        _, first, last = self.window()
        every = config.cost_every_steps
        at = np.arange(first + every, last + 1, every) if last - first >= every else np.array([last])
        state = np.stack([t.state for t in trajectories])  # (N, rows, nstate): after each recorded step
        rows = np.searchsorted(recorded_steps(last - first, trajectories[0].every), at - first - 1)
        qpos = state[:, rows, 1:1 + model.nq]
        finite = np.isfinite(state).all(axis=(1, 2))
        qpos = np.where(finite[:, None, None], qpos, ref.qpos[at][None])
        joints, com = self.kin(qpos)
        joint_err = np.linalg.norm(joints - self.ref_joints[at], axis=-1).mean(-1)  # (N, E)
        vertical = np.array([1.0, 1.0, config.vertical_weight])  # of the CoM and root errors
        com_err = np.linalg.norm((com - self.ref_com[at]) * vertical, axis=-1)
        root_err = np.linalg.norm((qpos[..., :3] - ref.qpos[at, :3]) * vertical, axis=-1)
        dot = np.abs(np.sum(qpos[..., 3:7] * ref.qpos[at, 3:7], axis=-1))
        ori_err = 2 * np.arccos(np.clip(dot, 0.0, 1.0))
        hinge_sq = ((qpos[..., 7:] - ref.qpos[at, 7:]) ** 2).mean(-1)
        per_state = ((joint_err / config.joint_scale_m) ** 2 + (com_err / config.com_scale_m) ** 2
                     + (root_err / config.root_scale_m) ** 2 + (ori_err / config.orientation_scale_rad) ** 2
                     + config.hinge_weight * hinge_sq / config.hinge_scale_rad ** 2)
        terminal = config.terminal_weight
        cost = (per_state.sum(1) + terminal * per_state[:, -1]) / (per_state.shape[1] + terminal)
        sigma = np.where(self.sigma > 0, self.sigma, 1.0)
        cost += config.effort_weight * ((cand / sigma) ** 2).mean((1, 2))
        sampled = first + recorded_steps(last - first, trajectories[0].every)
        drifting = joint_err > self.track.fall_error_m
        drift = np.where(drifting.any(1), at[np.argmax(drifting, axis=1)], np.inf)
        fall = np.minimum(drift, [self.first_touch(t.sensordata, sampled) for t in trajectories])  # inf: none
        fell = np.isfinite(fall)
        left = np.where(fell, (last - fall) / (last - first), 0.0)  # share of the horizon after it
        cost += config.fall_cost * fell * (1.0 + config.fall_time_weight * left)
        return np.where(finite, cost, config.fall_cost ** 2)

    def first_touch(self, sensordata: np.ndarray, steps: np.ndarray) -> float:
        """The first of steps ``steps`` (n,) whose sensor row of ``sensordata`` (n, nsensordata)
        holds a non-foot floor contact that is a fall (``TrackConfig.contact_rule``); inf if none."""
        touching = sensordata[:, self.p.layout.touch_sensor] > 0
        hits = forbidden_touches(touching, steps, self.p.allowed_touch).any(axis=1)
        return float(steps[np.argmax(hits)]) if hits.any() else np.inf

    def touched(self, sensordata: np.ndarray, steps: np.ndarray) -> bool:
        """Whether sensor rows ``sensordata`` (n, nsensordata), recorded at steps ``steps`` (n,),
        hold a non-foot floor contact that is a fall (``TrackConfig.contact_rule``)."""
        return bool(np.isfinite(self.first_touch(sensordata, steps)))

    def update(self, cand: np.ndarray, cost: np.ndarray, config: ProjectionConfig) -> None:
        """Softmax-weighted mean of the elites (MPPI over the top ``elite_fraction``); remembers
        the planning step's lowest cost."""
        self.best = min(self.best, float(cost.min()))
        n = max(2, int(np.ceil(config.elite_fraction * len(cost))))
        elite = np.argsort(cost, kind="stable")[:n]
        spread = max(cost[elite[-1]] - cost[elite[0]], 1e-12)
        weight = np.exp(-config.temperature * (cost[elite] - cost[elite[0]]) / spread)
        self.mean[:cand.shape[1]] = np.einsum("n,nkj->kj", weight / weight.sum(), cand[elite])

    @property
    def falling(self) -> bool:
        """Every sample of this planning step so far fell inside the horizon."""
        return self.best >= self.fall_cost

    def piece(self) -> Job:
        """Fix the next knot to the plan's mean; the committed piece (first knot interval) as a job
        from the committed state."""
        job = self.job
        first, last = int(self.grid[self.knot]), int(self.grid[self.knot + 1])
        self.offsets[self.knot + 1] = self.mean[0]
        self.control[first:last] = job.control[first:last] + interpolate_knots(
            self.offsets[self.knot:self.knot + 2], self.grid[self.knot:self.knot + 2], first, last)
        return Job(self.p.model, self.states[-1], self.control[first:last], job.control_spec)

    def step_exactly(self, piece: Job) -> tuple[np.ndarray, bool]:
        """(state after, non-foot floor contact) of ``piece`` stepped on the committed MjData as
        ``mujoco.rollout`` steps (controls by mj_setState, then mj_step): its qacc_warmstart carries
        over, so the pieces concatenate bit-exactly into one rollout from the initial state."""
        model = self.p.model
        sensors = np.empty((piece.nstep, model.nsensordata))
        for k, control in enumerate(piece.control):
            mujoco.mj_setState(model, self.data, control, piece.control_spec)
            mujoco.mj_step(model, self.data)
            sensors[k] = self.data.sensordata
        state = np.empty(piece.state0.size)
        mujoco.mj_getState(model, self.data, state, int(mujoco.mjtState.mjSTATE_FULLPHYSICS))
        return state, self.touched(sensors, self.grid[self.knot] + np.arange(piece.nstep))

    def commit(self, piece: Job, state: np.ndarray, touched: bool) -> None:
        """Take the state after the committed piece, shift the plan by one knot; once the body has
        fallen (track's rules), backtrack or, with no backtrack left, stop the search on the
        attempt that got furthest."""
        self.steps += piece.nstep
        self.best = np.inf
        self.states.append(state)
        self.knot += 1
        self.mean = np.concatenate([self.mean[1:], self.mean[-1:]])
        self.means.append(self.mean.copy())
        self.integration.append(self._integration_state())
        qpos = state[1:1 + self.p.model.nq]
        joints, _ = self.kin(qpos[None])
        error = np.linalg.norm(joints[0] - self.ref_joints[self.grid[self.knot]], axis=-1).mean()
        fell = touched or not error <= self.track.fall_error_m or not np.isfinite(state).all()
        if not fell:
            return
        stopped = int(self.grid[self.knot])  # the controls after it stay the open-loop ones
        if self.furthest is None or stopped > self.furthest[0]:
            self.furthest = (stopped, list(self.states), self.control.copy(), self.offsets.copy())
        if self.backtracks < self.max_backtracks:
            self.backtrack()
        else:
            self.stopped, self.states, self.control, self.offsets = self.furthest

    def backtrack(self) -> None:
        """Drop the last ``backtrack_s`` x (this backtrack's number) of the committed motion and go
        on from the committed state there: its plan mean, its MjData, open-loop controls after it;
        the sampling noise goes on from where it is (fresh samples), ``backtrack_scale`` times
        wider up to where the body fell."""
        self.backtracks += 1
        self.redo_until = self.knot
        knot = max(0, self.knot - self.backtracks * self.backtrack_knots)
        first = int(self.grid[knot])
        del self.states[knot + 1:], self.means[knot + 1:], self.integration[knot + 1:]
        self.knot = knot
        self.mean = self.means[knot].copy()
        self.offsets[knot + 1:] = 0.0
        self.control[first:] = self.job.control[first:]
        mujoco.mj_setState(self.p.model, self.data, self.integration[knot], int(mujoco.mjtState.mjSTATE_INTEGRATION))

    def _integration_state(self) -> np.ndarray:
        spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
        state = np.empty(mujoco.mj_stateSize(self.p.model, spec))
        mujoco.mj_getState(self.p.model, self.data, state, spec)
        return state

    def advance(self) -> float:
        """Seconds of motion committed beyond the furthest point reported so far (0 after a
        backtrack, until the search is past that point again)."""
        new = max(self.knot, self.reported)
        seconds = float(self.grid[new] - self.grid[self.reported]) * self.dt
        self.reported = new
        return seconds

    def plan(self) -> Plan:
        states = np.stack(self.states)
        full = np.full((len(self.grid), states.shape[1]), np.nan)
        full[:len(states)] = states
        return Plan(self.control, self.offsets, self.grid, full, self.rollouts, self.steps, self.wall, self.stopped,
                    self.backtracks)


def _round(clips: list[_Clip], scale: float, backend, config: ProjectionConfig, every: int) -> None:
    """One round of every clip's planning step: all samples in one ``backend.run`` call, which
    records every ``every``-th step (the states the cost reads: ``every`` = ``cost_every_steps``,
    or 1 for every step)."""
    cands = [c.candidates(scale, config) for c in clips]
    jobs = [job for c, cand in zip(clips, cands) for job in c.jobs(cand)]
    trajectories = backend.run(jobs, every=every)
    offset = 0
    for c, cand in zip(clips, cands):
        c.update(cand, c.cost(trajectories[offset:offset + len(cand)], cand, config), config)
        offset += len(cand)


def search(prepared: Sequence[Prepared], backend, config: ProjectionConfig, track: TrackConfig,
           progress: Callable[[int, float], None] | None = None) -> list[Plan]:
    """Optimise the controls of every prepared clip (``Prepared.job`` not None) in lock-step: each
    round's samples of all clips go to the backend in one ``run`` call. ``progress(i, seconds)``
    reports seconds of motion newly committed on clip i.

    On the ``mujoco`` backend the committed pieces are stepped on each clip's own MjData
    (``_Clip.step_exactly``: the final controls replay bit-exactly); on any other backend (MJWarp)
    they run through ``backend.run`` from the committed state, whose warmstart a ``Job`` does not
    carry, so the replay there (``Tracker.run``, the reported result) is close to, not equal to,
    the committed pieces. There the sample rollouts record only the states the cost reads (every
    ``cost_every_steps``: what comes back from the device), so their fall check sees the touch
    sensors at those steps; on the CPU they record every step (the cost and its touch check of
    every step, as the exact commits)."""
    config = config.validate()
    if track.assist:
        raise InputError("option 'assist': projection runs unassisted (TrackConfig(assist=False)), got assist=True")
    sigma = joint_sigma(config)
    exact = isinstance(backend, MujocoBackend)  # commit on the CPU MjData (bit-exact replay)
    every = 1 if exact else config.cost_every_steps
    clips = [_Clip(p, config, track, sigma) for p in prepared]
    while True:
        active = [c for c in clips if not c.done]
        if not active:
            break
        start = time.perf_counter()
        for round_ in range(config.iterations):
            _round(active, config.sigma_decay ** round_, backend, config, every)
        for round_ in range(config.rescue_rounds):  # wider rounds where every sample fell
            falling = [c for c in active if c.falling]
            if not falling:
                break
            _round(falling, config.rescue_scale * config.sigma_decay ** round_, backend, config, every)
        for _ in range(config.refine_rounds):  # more rounds where the best sample still tracks poorly
            poor = [c for c in active if config.refine_cost < c.best < config.fall_cost]
            if not poor:
                break
            _round(poor, config.sigma_decay ** (config.iterations - 1), backend, config, every)
        steps = [c.window()[2] - c.window()[1] for c in active]
        pieces = [c.piece() for c in active]
        if exact:
            done = [c.step_exactly(p) for c, p in zip(active, pieces)]
        else:  # on the backend itself (MJWarp: float32), from the committed state without warmstart
            done = [(t.state[-1], c.touched(t.sensordata, c.grid[c.knot] + np.arange(p.nstep)))
                    for c, p, t in zip(active, pieces, backend.run(pieces))]
        for c, p, (state, touched) in zip(active, pieces, done):
            c.commit(p, state, touched)
        elapsed = time.perf_counter() - start
        for c, n in zip(active, steps):  # the round's wall time shared by the clips' sample steps
            c.wall += elapsed * n / sum(steps)
            if progress is not None:
                progress(clips.index(c), c.advance())
    return [c.plan() for c in clips]


# ---- the public entry --------------------------------------------------------------------------
class Projector:
    """Projects (motion, identity) pairs onto what the identity's humanoid can perform, with one
    tracking configuration (unassisted) and backend; keeps bodies and models across calls."""

    def __init__(self, config: ProjectionConfig | None = None, track: TrackConfig | None = None,
                 backend: str | Backend = "auto"):
        track = track or TrackConfig(feedforward=True)
        if track.assist:
            raise InputError("option 'assist': projection runs unassisted, got assist=True")
        self.config = (config or ProjectionConfig()).validate()
        self.tracker = Tracker(track, backend)

    @property
    def track_config(self) -> TrackConfig:
        return self.tracker.config

    def project(self, items: Sequence[tuple], progress: Callable[[int, float], None] | None = None) -> list:
        """One ``ProjectionResult`` per (motion, identity) pair, in order (all searched together)."""
        motions = [load_motion(m) for m, _ in items]
        prepared = [self.tracker.prepare(m, i) for m, (_, i) in zip(motions, items)]
        runnable = [p for p in prepared if p.job is not None]
        plans = dict(zip(map(id, runnable), search(runnable, self.tracker.backend, self.config,
                                                     self.track_config, progress)))
        finals = []
        for p in prepared:
            plan = plans.get(id(p))
            finals.append(p if plan is None or p.job is None else dataclasses.replace(
                p, job=dataclasses.replace(p.job, control=plan.control)))
        results = self.tracker.run(finals)  # one backend call: one device batch on MJWarp
        return [ProjectionResult.of(result, p, motion, plans.get(id(p)), self.config)
                for result, p, motion in zip(results, prepared, motions)]

    def replay(self, motion, identity, control: np.ndarray):
        """The ``TrackResult`` of ``control`` (nstep, ncontrol) played open loop on ``motion`` with
        ``identity`` through track's path (``Tracker.run``): a projection's saved controls
        reproduce its result (bit-exactly on the CPU backend)."""
        prepared = self.tracker.prepare(motion, identity)
        if prepared.job is None or prepared.job.control.shape != np.shape(control):
            expected = None if prepared.job is None else prepared.job.control.shape
            raise InputError(f"field 'controls': expected shape {expected}"
                             f" for this motion and identity, got {np.shape(control)}")
        job = dataclasses.replace(prepared.job, control=np.asarray(control, dtype=np.float64))
        return self.tracker.run([dataclasses.replace(prepared, job=job)])[0]
