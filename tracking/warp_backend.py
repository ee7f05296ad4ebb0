"""MuJoCo Warp backend of PD tracking: thousands of (motion, identity) pairs stepped at once.

Same inputs as the CPU backend (``tracking.rollout.Job``: a compiled humanoid, its initial
mjSTATE_FULLPHYSICS state, the per-step controls in ``tracking.controller.control_spec``
layout) and the same outputs (``tracking.metrics`` turns them into ``TrackResult``), for
``nworld`` worlds per batch on one warp device (a CUDA GPU, or warp's "cpu" device for tests).

Identities: every world carries its own identity in ONE ``mujoco_warp.Model``. MJWarp gives
the per-world fields of a model a leading batch dimension (``types.Model`` fields whose shape
starts with "*", indexed ``worldid % shape[0]``: body_pos/ipos/iquat/mass/inertia/invweight0/
subtreemass, geom_size/pos/quat/rbound/aabb, actuator_gainprm/biasprm/forcerange/acc0, qpos0,
...). Humanoids of different identities share the kinematic tree, so ``put_model`` with
``batch_sizes={field: nworld}`` and each world's rows copied from its own compiled MjModel
simulate all identities in one launch. Only ``dof_length`` differs between identities and is
unbatched; MJWarp reads it for sleeping alone (``set_const`` docstring), which is off here.
Why not one model per identity group: see ``docs/gpu.md`` (measured by
``benchmarks/tracking_gpu.py --groups``): a group of g identities needs g separate step
launches of nworld / g worlds each, which leaves the GPU idle below ~4096 worlds per launch.

Per batch the controls are uploaded once as a (nworld, nstep, ncontrol) device array; small
kernels before and after each ``mujoco_warp.step`` read a device step counter, apply that
step's controls and reduce the step's results into device arrays (never per-step host
traffic). On CUDA the loop is captured in a CUDA graph (``wp.ScopedCapture``) of
``WarpOptions.graph_steps`` steps and replayed. Results come back once per batch.
Batches are pipelined through two host slots: batch k is enqueued (uploads, loop, output
copies) before batch k - 1's outputs are read, so the host fills inputs and splits outputs
while the device runs (``_Engine.launch`` / ``wait``).

Two result forms:
- ``WarpBackend.run(jobs)`` returns ``tracking.rollout.Trajectory`` objects (every step's state
  and sensors), a drop-in for the CPU backend's ``run`` (``tracking.metrics.evaluate`` applies
  unchanged); its memory grows with nstep x nworld, so it is meant for tests and small batches.
- ``track(items)`` / ``WarpBackend.run_reduced`` reduce on the device to what
  ``tracking.metrics.evaluate`` reads: the state and joint positions at the reference frames,
  running sums and moments of the forces at the frame-window edges (hat-weighted window
  means), per-step residual and effort scalars, the first divergence and the first non-foot
  floor contact (``tracking.reduced``: ``FramePlan``, ``Reduced``);
  ``tracking.reduced.evaluate_reduced`` turns that into the same ``TrackResult`` as ``evaluate``.

Batches larger than the device memory allows are split (``plan_worlds``), and a batch whose
contact or constraint buffers overflow (``Data.overflow``) is rerun with doubled buffers.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence

import numpy as np
import warp as wp

from humos_sim import options
from humos_sim.errors import InputError
from humos_sim.skeleton import NUM_JOINTS
from tracking import warp_kernels as kernels
from tracking.reduced import FramePlan, Reduced, evaluate_reduced_batch, frame_plan
from tracking.rollout import BACKEND_CHOICES

_NSCALAR = 5  # per-step scalars: sum tau^2, sum |tau|, sum |tau qd|, |residual force|, |residual torque|
_OVERFLOW_FATAL = 0b1111  # OverflowType NEFC | NJMAX_NNZ | BROADPHASE | NARROWPHASE (mujoco_warp types.py)
_MAX_BUFFER_DOUBLINGS = 3
# Jobs per Reduced that iter_reduced yields (ours): small enough that evaluating the first piece
# overlaps copying out the rest of a batch, large enough to vectorise the evaluation.
_YIELD_WORLDS = 1024
# Host threads filling a batch's controls (ours): at most this many, each with at least
# _FILL_VALUES_PER_THREAD floats (~16 MB; smaller batches fill on the calling thread).
_FILL_THREADS = 8
_FILL_VALUES_PER_THREAD = 1 << 22
# Engine arrays with a host buffer: the inputs ``_batch_inputs`` fills (qfrc only for jobs with
# applied forces, the slots and reference only in reduced mode), the outputs read back.
_INPUTS = ("control", "qpos_init", "qvel_init", "nsteps")
_REDUCED_INPUTS = ("cum_slot", "frame_slot", "ref_qpos", "window", "window_coef")
_REDUCED_OUTPUTS = ("window_mean", "frame_qpos", "joint_error", "relative_error", "hinge_error", "scalars", "diverged",
                    "touch")
_FULL_OUTPUTS = ("states", "sensors")
_REDUCTIONS = "reductions"  # key of the captured graph of _Engine._reductions
_MODEL_PREFIX = "model."  # host buffer names of the batched model fields


def select_backend(name: str) -> str:
    """The tracking backend ``name`` stands for: "auto" is "warp" when warp sees a CUDA device,
    else "mujoco"; "mujoco" and "warp" are themselves."""
    if name not in BACKEND_CHOICES:
        raise InputError(f"option 'backend': expected one of {BACKEND_CHOICES}, got {name!r}")
    if name != "auto":
        return name
    _init_warp()
    return "warp" if wp.get_cuda_device_count() > 0 else "mujoco"


def _init_warp() -> None:
    """Initialise warp quietly (no banner, no module-load lines on stdout)."""
    if wp.config.log_level < wp.LOG_WARNING:
        wp.config.log_level = wp.LOG_WARNING
    wp.init()


@dataclasses.dataclass(frozen=True)
class WarpOptions:
    """How the MuJoCo Warp backend lays out and runs its batches."""

    device: str | None = None
    """Warp device ("cuda:0", "cpu"); None: the first CUDA device if there is one, else "cpu"."""
    max_worlds: int | None = None
    """Most worlds in one batch; None: as many as device memory allows (CPU device: 4096)."""
    memory_fraction: float = 0.85
    """Share of the device's free memory one batch may take (the rest is headroom for warp's
    allocator and the CUDA graph), and of the host's available memory its host buffers may."""
    nconmax: int = 64
    """Contacts allocated per world (a pool of nconmax x nworld shared by all worlds). Standing
    on both feet makes 16 floor contacts (4 per foot box); a body lying flat ~50."""
    njmax: int = 256
    """Constraint rows per world: 4 per pyramidal contact, 1 per active joint limit (a fallen
    body: ~200). An overflow reruns the batch with both doubled."""
    graph_steps: int = 50
    """Physics steps per captured CUDA graph (replayed nstep / graph_steps times)."""
    cuda_graph: bool = True
    """Capture the step loop in a CUDA graph on CUDA devices (False: launch step by step)."""

    def validate(self, prefix: str = "") -> WarpOptions:
        options.check_types(self, prefix)
        for name in ("max_worlds", "nconmax", "njmax", "graph_steps"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise options.bad_value(options.path(prefix, name), "an integer >= 1", getattr(self, name))
        options.in_range(self, "memory_fraction", 0.0, 1.0, low_open=True, prefix=prefix)
        return self

    def resolved_device(self) -> str:
        _init_warp()
        if self.device is not None:
            return str(wp.get_device(self.device))
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"


# ---- model: one tree, many identities -------------------------------------------------------
_UNBATCHED_UNUSED = frozenset({"dof_length"})
"""Unbatched MJWarp Model fields that may differ between identities because they are unused
here: dof_length weights velocities only for sleeping (mujoco_warp set_const docstring)."""


def _model_fields():
    """(batchable, shared) names of MJWarp Model array fields that MjModel also has."""
    from mujoco_warp._src import types, warp_util  # noqa: PLC0415

    batchable, shared = [], []
    for f in dataclasses.fields(types.Model):
        if not warp_util.is_array_spec(f.type):
            continue
        shape = getattr(f.type, "shape", ())
        (batchable if shape and shape[0] == "*" else shared).append(f.name)
    return batchable, shared


def _tree_key(model) -> tuple:
    """Jobs whose models have equal keys can share one batched MJWarp model."""
    import hashlib  # noqa: PLC0415

    _, shared = _model_fields()
    digest = hashlib.sha1()
    for name in shared:
        if name in _UNBATCHED_UNUSED or not hasattr(model, name):
            continue
        value = getattr(model, name)
        if isinstance(value, np.ndarray):
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(value).tobytes())
    opt = model.opt
    scalars = (model.nq, model.nv, model.nu, model.nbody, model.ngeom, model.nmocap, model.nsensordata,
               model.neq, opt.timestep, opt.integrator, opt.solver, opt.cone, opt.iterations,
               opt.ls_iterations, opt.tolerance, tuple(opt.gravity), opt.disableflags, opt.enableflags)
    return scalars + (digest.hexdigest(),)


def _identity_fields(models: Sequence) -> list[str]:
    """Batchable fields whose values differ between ``models`` (those get one row per world)."""
    batchable, _ = _model_fields()
    out = []
    for name in batchable:
        if not hasattr(models[0], name):
            continue
        first = np.asarray(getattr(models[0], name))
        if any(not np.array_equal(first, np.asarray(getattr(m, name))) for m in models[1:]):
            out.append(name)
    return out


# ---- data in: jobs -> batches -------------------------------------------------------------------


def _ncontrol_layout(model, ncontrol: int) -> tuple[int, int]:
    """(nu, has_mocap) of a control row in ``control_spec`` layout (ctrl, [mocap pos, quat])."""
    if ncontrol == model.nu:
        return model.nu, 0
    if ncontrol == model.nu + 7 and model.nmocap == 1:
        return model.nu, 1
    raise InputError(f"control rows of width {ncontrol}: expected nu={model.nu} or nu+7 with one mocap body")


class _Engine:
    """Device arrays, the batched model and the captured graph for batches of one model tree.

    Two host slots (pinned on CUDA) take turns: while the device runs the batch launched from
    one, the caller fills the next batch's inputs into the other (``staging``) and reads the
    previous batch's outputs from it (``outputs``). Every copy and launch of a batch goes on the
    device's one stream, so a batch's uploads wait for the previous batch's kernels.
    """

    def __init__(self, template, fields: list[str], nworld: int, nstep: int, nframe: int, nslot: int,
                 nwindow: int, ncontrol: int, nqfrc: int, mode: str, device: str, options: WarpOptions,
                 plan_layout, max_speed: float):
        import mujoco_warp as mjw  # noqa: PLC0415

        self.template, self.fields, self.nworld, self.nstep = template, fields, nworld, nstep
        self.mode, self.device, self.options, self.max_speed = mode, device, options, max_speed
        self.nu, self.has_mocap = _ncontrol_layout(template, ncontrol)
        self.njoint = template.nv - 6
        self.has_qfrc = 1 if nqfrc else 0
        reduce = mode == "reduced"
        specs = _array_specs(nstep, nframe, nslot, nwindow, ncontrol, template.nq, template.nv,
                             template.nsensordata, bool(nqfrc), mode)
        self.cuda = wp.get_device(device).is_cuda
        with wp.ScopedDevice(device):
            self.m = mjw.put_model(template, batch_sizes={f: nworld for f in fields})
            self.m.opt.warn_overflow = 0
            self.d = mjw.make_data(template, nworld=nworld, nconmax=options.nconmax, njmax=options.njmax)
            self.step = wp.zeros(1, dtype=int)
            for name, (shape, dtype) in specs.items():
                setattr(self, name, wp.zeros((nworld,) + shape, dtype=dtype))
            layout = plan_layout
            self.wrench_adr = int(layout.wrench_sensor.start) if reduce else 0
            self.assist_adr = (int(layout.assist_sensor.start)
                               if reduce and layout.assist_sensor.stop > layout.assist_sensor.start else -1)
            touch = np.asarray(layout.touch_sensor, dtype=np.int32) if layout is not None else np.zeros(0, np.int32)
            self.touch_adr = wp.array(touch, dtype=int)
            ids = np.asarray(layout.body_ids, dtype=np.int32) if layout is not None else np.zeros(0, np.int32)
            self.body_ids = wp.array(ids, dtype=int)
            # per slot: device time from the first upload, to the end of the kernels, to the end of the copies
            self._events = [[wp.Event(enable_timing=True) for _ in range(3)] if self.cuda else None
                            for _ in range(2)]
        self._uploads, self._downloads = _host_arrays(bool(nqfrc), mode)
        arrays = {name: getattr(self, name) for name in self._uploads + self._downloads}
        arrays.update({_MODEL_PREFIX + name: getattr(self.m, name) for name in fields}, overflow=self.d.overflow)
        self._slots = [{name: wp.empty(a.shape, dtype=a.dtype, device="cpu", pinned=self.cuda)
                        for name, a in arrays.items()} for _ in range(2)]
        self._next = 0
        self.bytes_per_world = 0
        """Device bytes per world it was planned with (set by its builder, for BatchReport)."""
        self._graphs: dict = {}  # captured CUDA graphs (``_captured``)
        self.warm = False

    def staging(self, name: str) -> np.ndarray:
        """The host buffer of the next ``launch`` for input ``name`` (an engine array, or
        ``"model." + field`` for a batched model field): fill it in place."""
        return self._slots[self._next][name].numpy()

    def outputs(self, launched: "_Launched") -> dict[str, np.ndarray]:
        """The host copies of a waited-for batch's outputs, valid until the launch after the
        next one (which reuses its slot)."""
        return {name: self._slots[launched.slot][name].numpy() for name in self._downloads}

    # ---- one iteration of the loop (pre, step, post, advance) ----
    def _iteration(self) -> None:
        import mujoco_warp as mjw  # noqa: PLC0415

        m, d = self.m, self.d
        reduce = 1 if self.mode == "reduced" else 0
        wp.launch(kernels.pre_step, dim=self.nworld,
                  inputs=[m.actuator_gainprm, m.actuator_biasprm, m.actuator_forcerange, d.qpos, d.qvel,
                          self.step, self.nsteps, self.control, self.qfrc, self.nu, self.has_mocap,
                          self.has_qfrc, self.njoint, reduce, self.cum_slot, self.frame_slot],
                  outputs=[d.ctrl, d.qfrc_applied, d.mocap_pos, d.mocap_quat, self.acc, self.cum,
                           self.frame_qpos, self.scalars])
        mjw.step(m, d)
        wp.launch(kernels.post_step, dim=self.nworld,
                  inputs=[d.xpos, d.sensordata, self.step, self.nsteps, self.qpos_init,
                          float(self.template.opt.timestep), float(self.max_speed), reduce,
                          1 if self.mode == "full" else 0, self.wrench_adr, self.assist_adr, self.touch_adr,
                          self.body_ids, self.frame_slot],
                  outputs=[d.qpos, d.qvel, self.acc, self.scalars, self.frame_xpos, self.states, self.sensors,
                           self.diverged, self.touch])
        wp.launch(kernels.advance, dim=1, inputs=[], outputs=[self.step])

    def _reset(self) -> None:
        """Every world at its uploaded initial state, nothing recorded yet (stream-ordered)."""
        import mujoco_warp as mjw  # noqa: PLC0415

        mjw.reset_data(self.m, self.d)
        wp.copy(self.d.qpos, self.qpos_init)
        wp.copy(self.d.qvel, self.qvel_init)
        self.step.zero_()
        self.diverged.fill_(-1)
        self.touch.fill_(-1)
        self.acc.zero_()
        self.d.overflow.zero_()

    def launch(self, nstep: int) -> "_Launched":
        """Enqueue one batch of at most ``nstep`` steps, its inputs filled into ``staging``:
        uploads, simulation, reference kinematics and the copies of its outputs into its host
        slot. Returns at once on CUDA (after compiling and capturing on the engine's first
        batch); ``wait`` before reading ``outputs``."""
        slot, self._next = self._next, 1 - self._next
        host, events = self._slots[slot], self._events[slot]
        iterations = nstep + 1 if self.mode == "reduced" else nstep  # +1: FK/sums at the last frame
        with wp.ScopedDevice(self.device):
            t0 = time.perf_counter()
            if events is not None:
                wp.record_event(events[0])
            for name in self.fields:
                wp.copy(getattr(self.m, name), host[_MODEL_PREFIX + name])
            for name in self._uploads:
                wp.copy(getattr(self, name), host[name])
            t_uploads = time.perf_counter()
            use_graph = self.options.cuda_graph and self.cuda
            replays, rest = divmod(iterations, self.options.graph_steps) if use_graph else (0, iterations)
            # on CUDA: graphs of graph_steps steps, of the remainder, of the reductions after the loop
            keys = ([self.options.graph_steps] + [rest] * (rest > 0) + [_REDUCTIONS] * (self.mode == "reduced")
                    if use_graph else [])
            warmup = 0.0
            if not self.warm or any(key not in self._graphs for key in keys):
                t_warm = time.perf_counter()
                if not self.warm:
                    self._reset()
                    self._iteration()  # compiles and loads every module before any capture
                    if _REDUCTIONS in keys:
                        self._reductions()
                    wp.synchronize_device()
                    self.warm = True
                for key in keys:
                    self._captured(key)
                warmup = time.perf_counter() - t_warm
            t_reset = time.perf_counter()
            self._reset()
            t_loop = time.perf_counter()
            if use_graph:
                # graph launches only: with the remainder's steps and the reference FK of every
                # frame launched one by one (hundreds of launches), ``launch`` took as long as
                # the device did (H200, 8192 worlds: 2.74 s of 2.74), leaving nothing to overlap;
                # CUDA's launch queue filling up is the likely cause
                for _ in range(replays):
                    wp.capture_launch(self._graphs[keys[0]])
                for key in keys[1:]:
                    wp.capture_launch(self._graphs[key])
            else:
                for _ in range(iterations):
                    self._iteration()
                if self.mode == "reduced":
                    self._reductions()
            t_downloads = time.perf_counter()
            if events is not None:
                wp.record_event(events[1])
            for name in self._downloads:
                wp.copy(host[name], getattr(self, name))
            wp.copy(host["overflow"], self.d.overflow)
            if events is not None:
                wp.record_event(events[2])
            t_end = time.perf_counter()
        phases = {"uploads": t_uploads - t0, "reset": t_loop - t_reset, "loop": t_downloads - t_loop,
                  "downloads": t_end - t_downloads}
        return _Launched(slot, warmup, phases)

    def wait(self, launched: "_Launched") -> tuple[int, float, float]:
        """Block until a launched batch's outputs are on the host: (its fatal overflow bits,
        device seconds of its uploads and kernels, device seconds of its output copies). On
        warp's CPU device ``launch`` ran it all; its seconds are the launch's."""
        events = self._events[launched.slot]
        seconds, copy_seconds = launched.host_seconds, 0.0
        if events is not None:
            wp.synchronize_event(events[2])
            seconds = wp.get_event_elapsed_time(events[0], events[1], synchronize=False) / 1e3
            copy_seconds = wp.get_event_elapsed_time(events[1], events[2], synchronize=False) / 1e3
        overflow = int(np.bitwise_or.reduce(self._slots[launched.slot]["overflow"].numpy() & _OVERFLOW_FATAL))
        return overflow, seconds, copy_seconds

    def _captured(self, what: int | str) -> None:
        """Capture the CUDA graph of ``what`` steps, or of the reductions after the loop
        (``_REDUCTIONS``), into ``_graphs`` unless it is there."""
        if what in self._graphs:
            return
        with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
            if what == _REDUCTIONS:
                self._reductions()
            else:
                for _ in range(what):
                    self._iteration()
        self._graphs[what] = capture.graph

    def _reductions(self) -> None:
        """After the loop (reduced mode): per-frame errors and window means."""
        self._frame_errors()
        wp.launch(kernels.window_means, dim=self.window_mean.shape,
                  inputs=[self.cum, self.window, self.window_coef], outputs=[self.window_mean])

    def _frame_errors(self) -> None:
        """Per-frame joint and hinge errors: MuJoCo positions of the SMPL bodies at every
        world's reference frames (each world with its own identity, by MJWarp forward
        kinematics after the simulation) against those of the simulated frames."""
        import mujoco_warp as mjw  # noqa: PLC0415

        nq, nbody = self.template.nq, self.body_ids.shape[0]
        for frame in range(self.ref_qpos.shape[1]):
            wp.launch(kernels.set_frame_qpos, dim=(self.nworld, nq), inputs=[frame, self.ref_qpos],
                      outputs=[self.d.qpos])
            mjw.kinematics(self.m, self.d)
            wp.launch(kernels.get_frame_xpos, dim=(self.nworld, nbody), inputs=[self.d.xpos, frame, self.body_ids],
                      outputs=[self.ref_xpos])
        wp.launch(kernels.frame_errors, dim=(self.nworld, self.ref_qpos.shape[1]),
                  inputs=[self.frame_xpos, self.ref_xpos, self.frame_qpos, self.ref_qpos],
                  outputs=[self.joint_error, self.relative_error, self.hinge_error])


@dataclasses.dataclass(frozen=True)
class _Launched:
    """A batch enqueued by ``_Engine.launch``."""

    slot: int
    """Its host slot (inputs read, outputs written)."""
    warmup_seconds: float
    """Host seconds compiling and capturing (the engine's first batch only)."""
    phases: dict[str, float]
    """Host seconds enqueuing it by phase: uploads, reset, loop (simulation and reductions),
    downloads."""

    @property
    def host_seconds(self) -> float:
        """Host seconds enqueuing it (on warp's CPU device: running it)."""
        return sum(self.phases.values())


def _fill_rows(out: np.ndarray, values: np.ndarray) -> None:
    """out[:] = values (t, ...) cut or extended to out's rows by holding the last row."""
    n = min(out.shape[0], values.shape[0])
    out[:n] = values[:n]
    if n < out.shape[0]:
        out[n:] = values[n - 1]


# ---- memory -----------------------------------------------------------------------------------
def _array_specs(nstep: int, nframe: int, nslot: int, nwindow: int, ncontrol: int, nq: int, nv: int,
                 nsensor: int, nqfrc: bool, mode: str) -> dict[str, tuple[tuple[int, ...], type]]:
    """Per-world shape (the leading nworld axis left out) and dtype of each engine array besides
    MJWarp's; an array that the mode (or a job without applied forces) does not use gets one
    element per world."""
    njoint = nv - 6
    nacc = kernels.NACC_FIXED + njoint
    always = {"nsteps": ((), int), "control": ((nstep, ncontrol), float), "qfrc": ((nstep, nv), float),
              "qpos_init": ((nq,), float), "qvel_init": ((nv,), float), "diverged": ((2,), int),
              "touch": ((2,), int)}
    reduced = {"acc": ((2 * nacc,), wp.float64), "cum_slot": ((nstep + 1,), int), "frame_slot": ((nstep + 1,), int),
               "cum": ((nslot, 2 * nacc), wp.float64), "window": ((nwindow, 3), int),
               "window_coef": ((nwindow, 4), wp.float64),
               "window_mean": ((nwindow, nacc), wp.float64), "frame_qpos": ((nframe, nq), float),
               "frame_xpos": ((nframe, NUM_JOINTS), wp.vec3), "ref_qpos": ((nframe, nq), float),
               "ref_xpos": ((nframe, NUM_JOINTS), wp.vec3), "joint_error": ((nframe, NUM_JOINTS), float),
               "relative_error": ((nframe, NUM_JOINTS), float), "hinge_error": ((nframe, njoint), float),
               "scalars": ((nstep, _NSCALAR), float)}
    full = {"states": ((nstep, 1 + nq + nv), float), "sensors": ((nstep, nsensor), float)}
    unused = ({"qfrc"} if not nqfrc else set()) | (set(full) if mode == "reduced" else set(reduced))
    return {name: ((1,) * len(shape) if name in unused else shape, dtype)
            for name, (shape, dtype) in {**always, **reduced, **full}.items()}


def _host_arrays(nqfrc: bool, mode: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(uploaded, downloaded) engine arrays: those with a host buffer in each slot."""
    reduce = mode == "reduced"
    uploads = _INPUTS + (("qfrc",) if nqfrc else ()) + (_REDUCED_INPUTS if reduce else ())
    return uploads, (_REDUCED_OUTPUTS if reduce else _FULL_OUTPUTS)


def _bytes_per_world(nstep: int, nframe: int, nslot: int, nwindow: int, ncontrol: int, nq: int, nv: int,
                     nsensor: int, nqfrc: bool, mode: str) -> tuple[int, int]:
    """(device, host) bytes one world's inputs and outputs take besides its MJWarp Data and
    model rows: the engine arrays, and their host buffers in the engine's two slots."""
    specs = _array_specs(nstep, nframe, nslot, nwindow, ncontrol, nq, nv, nsensor, nqfrc, mode)
    size = {name: math.prod(shape) * wp.types.type_size_in_bytes(dtype) for name, (shape, dtype) in specs.items()}
    uploads, downloads = _host_arrays(nqfrc, mode)
    return sum(size.values()), 2 * sum(size[name] for name in uploads + downloads)


_DATA_BYTES: dict[tuple, int] = {}


def data_bytes_per_world(model, options: WarpOptions, device: str) -> int:
    """Device memory one world of ``model`` takes (MJWarp Data and the batched model rows).

    On CUDA it is measured: the device's free memory before and after ``make_data`` of 256
    worlds (warp allocates eagerly); elsewhere it is the sum of the arrays' sizes.
    """
    import mujoco_warp as mjw  # noqa: PLC0415

    key = (_tree_key(model), options.nconmax, options.njmax, device)
    if key in _DATA_BYTES:
        return _DATA_BYTES[key]
    probe = 256
    dev = wp.get_device(device)
    with wp.ScopedDevice(device):
        batchable, _ = _model_fields()
        fields = [f for f in batchable if hasattr(model, f)]
        wp.synchronize_device()
        free0 = dev.free_memory if dev.is_cuda else 0
        m = mjw.put_model(model, batch_sizes={f: probe for f in fields})
        d = mjw.make_data(model, nworld=probe, nconmax=options.nconmax, njmax=options.njmax)
        wp.synchronize_device()
        measured = (free0 - dev.free_memory) if dev.is_cuda else 0
        counted = _capacity(d) + _capacity(m)
        del m, d
    per_world = int(math.ceil(max(measured, counted) / probe))
    _DATA_BYTES[key] = per_world
    return per_world


def _capacity(obj) -> int:
    total = 0
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name, None)
        if isinstance(value, wp.array):
            total += value.capacity
        elif dataclasses.is_dataclass(value):
            total += _capacity(value)
    return total


def _host_available_bytes() -> int:
    """Host memory available for new allocations (Linux MemAvailable, else free pages)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def plan_worlds(per_world_bytes: int, njobs: int, options: WarpOptions, device: str, host_bytes: int = 0) -> int:
    """Worlds per batch: all jobs if they fit, else what the free device memory allows and the
    available host memory (``host_bytes`` per world: the host buffers) allows."""
    dev = wp.get_device(device)
    cap = options.max_worlds or (njobs if dev.is_cuda else min(njobs, 4096))
    limits = []
    if dev.is_cuda:
        wp.synchronize_device(device)
        limits.append(("device", per_world_bytes, dev.free_memory))
    if host_bytes:
        limits.append(("host", host_bytes, _host_available_bytes()))
    for where, need, free in limits:
        fit = int(options.memory_fraction * free // max(need, 1))
        if fit < 1:
            raise InputError(f"one world needs {need / 2**20:.1f} MiB of {where} memory, more than the "
                             f"{free / 2**20:.1f} MiB free")
        cap = min(cap, fit)
    return max(1, min(cap, njobs))


# ---- the backend -------------------------------------------------------------------------------
@dataclasses.dataclass
class BatchReport:
    """What one batch did (for benchmarks and logs). Batches overlap: the host fills a batch's
    inputs and reads the previous batch's outputs while the device runs it, so the device and
    host seconds of a call add up to more than its wall time."""

    nworld: int
    njobs: int
    nstep: int
    seconds: float
    """Device seconds of its uploads, simulation and reference kinematics (CUDA events; warp's
    CPU device: the host seconds of running them). The engine's first batch includes its
    compilation run."""
    bytes_per_world: int
    buffer_doublings: int
    build_seconds: float = 0.0
    """Building the engine (batched model, data, device and host buffers) and compiling and
    capturing its loop, on its first batch; 0 when a previous batch's or call's engine was reused."""
    input_seconds: float = 0.0
    """Host seconds filling the batch's host input buffers (``_batch_inputs``)."""
    launch_seconds: float = 0.0
    """Host seconds enqueuing it (on warp's CPU device: running it)."""
    launch_phases: dict[str, float] = dataclasses.field(default_factory=dict)
    """``launch_seconds`` by phase (uploads, reset, loop, downloads): where enqueuing blocked,
    if it did."""
    copy_seconds: float = 0.0
    """Device seconds copying its outputs to the host."""
    wait_seconds: float = 0.0
    """Host seconds blocked waiting for it to finish on the device."""
    output_seconds: float = 0.0
    """Host seconds reading its results and splitting them per job (the caller's work on the
    yielded batch is included when it runs inline)."""


class WarpBackend:
    """Tracking backend on MuJoCo Warp (``run`` has the CPU backend's signature)."""

    name = "warp"

    def __init__(self, options: WarpOptions | None = None, max_speed: float = 1.0e3):
        self.options = (options or WarpOptions()).validate()
        self.max_speed = float(max_speed)
        self.device = self.options.resolved_device()
        self.reports: list[BatchReport] = []
        self._engine_cache: tuple[tuple, _Engine] | None = None

    def _cached_engine(self, key: tuple) -> "_Engine | None":
        """The last batch's engine if it was built for ``key`` (same tree, shapes, mode and job
        count), else None; any other cached engine is released first, so that its device memory
        is free before the next one is planned."""
        cached, self._engine_cache = self._engine_cache, None
        if cached is not None and cached[0] == key:
            self._engine_cache = cached
            return cached[1]
        return None

    def release(self) -> None:
        """Free the cached engine's device and pinned host memory now."""
        self._engine_cache = None

    def run(self, jobs: Sequence, progress: Callable[[int], None] | None = None) -> list:
        """Every job's ``tracking.rollout.Trajectory`` (the state after every step, the sensors
        of every step), like ``MujocoBackend.run``. Memory grows with nstep: for small batches."""
        from tracking.rollout import Trajectory  # noqa: PLC0415

        out = [None] * len(jobs)
        for idx, outputs in self._batches(jobs, None, "full", progress):
            states, sensors = outputs["states"], outputs["sensors"]
            for w, i in enumerate(idx):
                job = jobs[i]
                state = np.zeros((job.nstep, job.state0.size))
                state[:, :states.shape[2]] = states[w, :job.nstep]
                out[i] = Trajectory(state=state, sensordata=sensors[w, :job.nstep].astype(np.float64))
        return out

    def run_reduced(self, jobs: Sequence, plans: Sequence[FramePlan],
                    progress: Callable[[int], None] | None = None) -> list[Reduced]:
        """Every job's device-reduced outcome (a ``Reduced`` of one job each)."""
        out = [None] * len(jobs)
        for idx, reduced in self.iter_reduced(jobs, plans, progress):
            for k, i in enumerate(idx):
                out[i] = reduced.item(k)
        return out

    def iter_reduced(self, jobs: Sequence, plans: Sequence[FramePlan],
                     progress: Callable[[int], None] | None = None):
        """Yield (job indices, their ``Reduced``) per batch and per ``FramePlan.shape_key``
        within it, in pieces of at most ``_YIELD_WORLDS`` jobs (a caller evaluating on a thread
        starts on the first while the next are copied out). The device runs the next batch
        meanwhile (``_batches``). The arrays are copies: the engine's buffers are reused."""
        for idx, outputs in self._batches(jobs, plans, "reduced", progress):
            window_mean, frame_qpos, scalars = outputs["window_mean"], outputs["frame_qpos"], outputs["scalars"]
            errors = [outputs[name] for name in ("joint_error", "relative_error", "hinge_error")]
            diverged, touch = outputs["diverged"], outputs["touch"]
            groups: dict[tuple, list[int]] = {}
            for w, i in enumerate(idx):
                groups.setdefault(plans[i].shape_key, []).append(w)
            pieces = [(key, worlds[start:start + _YIELD_WORLDS]) for key, worlds in groups.items()
                      for start in range(0, len(worlds), _YIELD_WORLDS)]
            for (nstep, nwindow), worlds in pieces:
                w = np.asarray(worlds)
                group_plans = [plans[idx[k]] for k in worlds]
                frames = np.stack([p.frame_index for p in group_plans])
                rows = w[:, None]
                yield [idx[k] for k in worlds], Reduced(
                    frame_qpos=frame_qpos[rows, frames].astype(np.float64),
                    joint_error=errors[0][rows, frames].astype(np.float64),
                    relative_error=errors[1][rows, frames].astype(np.float64),
                    hinge_error=errors[2][rows, frames].astype(np.float64),
                    window_means=window_mean[w, :nwindow],
                    step_scalars=scalars[w, :nstep],
                    diverged_step=diverged[w, 0], diverged_code=diverged[w, 1],
                    first_touch_step=touch[w, 0], first_touch_mask=touch[w, 1],
                    max_speed=self.max_speed)

    # ---- batching ----
    def _batches(self, jobs, plans, mode, progress):
        """Yield (job indices, ``_Engine.outputs``) batch by batch, pipelined: batch k is
        launched before batch k - 1 is yielded, so the device runs it while the caller reads
        k - 1's outputs and the next inputs are filled. The outputs are valid until the
        generator is resumed."""
        groups: dict[tuple, list[int]] = {}
        tree_keys: dict[int, tuple] = {}
        for i, job in enumerate(jobs):
            if id(job.model) not in tree_keys:
                tree_keys[id(job.model)] = _tree_key(job.model)
            key = (tree_keys[id(job.model)], job.control_spec, job.control.shape[1])
            groups.setdefault(key, []).append(i)
        for members in groups.values():
            members = sorted(members, key=lambda i: -jobs[i].nstep)
            models = list({id(jobs[i].model): jobs[i].model for i in members}.values())
            fields = _identity_fields(models) if len(models) > 1 else []
            template = jobs[members[0]].model
            nstep_max = jobs[members[0]].nstep
            ncontrol = jobs[members[0]].control.shape[1]
            qfrc = getattr(jobs[members[0]], "qfrc_applied", None) is not None
            nframe = max(len(plans[i].unique_steps) for i in members) if plans else 1
            nslot = max(len(plans[i].edges) for i in members) if plans else 1
            nwindow = max(len(plans[i].frame_steps) for i in members) if plans else 1
            layout = plans[members[0]].layout if plans else None
            key = (tree_keys[id(template)], jobs[members[0]].control_spec, tuple(fields), nstep_max, nframe,
                   nslot, nwindow, ncontrol, qfrc, mode, len(members))
            engine = self._cached_engine(key)
            options = self.options if engine is None else engine.options
            for doubling in range(_MAX_BUFFER_DOUBLINGS + 1):
                build = 0.0
                if engine is None:
                    t0 = time.perf_counter()
                    io_bytes, host_bytes = _bytes_per_world(nstep_max, nframe, nslot, nwindow, ncontrol,
                                                            template.nq, template.nv, template.nsensordata, qfrc,
                                                            mode)
                    per_world = data_bytes_per_world(template, options, self.device) + io_bytes
                    nworld = plan_worlds(per_world, len(members), options, self.device, host_bytes)
                    engine = _Engine(template, fields, nworld, nstep_max, nframe, nslot, nwindow, ncontrol,
                                     int(qfrc), mode, self.device, options, layout, self.max_speed)
                    engine.bytes_per_world = per_world
                    build = time.perf_counter() - t0
                done, flight = [], None
                try:
                    for start in range(0, len(members), engine.nworld):
                        idx = members[start:start + engine.nworld]
                        t0 = time.perf_counter()
                        nstep = _batch_inputs(jobs, plans, idx, engine)
                        input_seconds = time.perf_counter() - t0
                        launched = engine.launch(nstep)
                        report = BatchReport(engine.nworld, len(idx), nstep, 0.0, engine.bytes_per_world,
                                             doubling, build + launched.warmup_seconds, input_seconds,
                                             launched.host_seconds, launch_phases=launched.phases)
                        build = 0.0
                        previous, flight = flight, (idx, launched, report)
                        if previous is not None:
                            if not (yield from self._deliver(engine, *previous, progress)):
                                break
                            done.extend(previous[0])
                    else:
                        previous, flight = flight, None
                        if previous is not None and (yield from self._deliver(engine, *previous, progress)):
                            done.extend(previous[0])
                finally:
                    if flight is not None:  # an overflow, or the caller stopped: let it finish first
                        engine.wait(flight[1])
                if len(done) == len(members):
                    self._engine_cache = (key, engine)
                    break
                engine = None  # releases the overflowed engine before the larger one is planned
                members = [i for i in members if i not in set(done)]
                options = dataclasses.replace(options, nconmax=2 * options.nconmax, njmax=2 * options.njmax)
            else:
                raise RuntimeError(f"MuJoCo Warp contact/constraint buffers overflowed even at nconmax="
                                   f"{options.nconmax // 2}, njmax={options.njmax // 2} per world")

    def _deliver(self, engine: _Engine, idx: list[int], launched: _Launched, report: BatchReport, progress):
        """Wait for a launched batch; yield its outputs unless its buffers overflowed. Returns
        whether it was yielded."""
        t0 = time.perf_counter()
        overflow, report.seconds, report.copy_seconds = engine.wait(launched)
        report.wait_seconds = time.perf_counter() - t0
        if overflow:
            return False
        self.reports.append(report)
        t0 = time.perf_counter()
        yield idx, engine.outputs(launched)
        report.output_seconds = time.perf_counter() - t0
        if progress is not None:
            progress(len(idx))
        return True


def _batch_inputs(jobs, plans, idx: list[int], engine: _Engine) -> int:
    """Fill the engine's staging slot with the batch of jobs ``idx``, padded to the engine's
    worlds with copies of its first job (float32; padding worlds record nothing). Returns the
    steps of its longest job."""
    nworld = engine.nworld
    padded = idx + [idx[0]] * (nworld - len(idx))
    models = list({id(jobs[i].model): jobs[i].model for i in padded}.values())  # distinct, in order
    index = {id(m): k for k, m in enumerate(models)}
    model_index = np.array([index[id(jobs[i].model)] for i in padded])
    for name in engine.fields:  # each world's identity rows of the batched model
        rows = engine.staging(_MODEL_PREFIX + name)
        table = np.stack([np.asarray(getattr(m, name), dtype=np.float64) for m in models])
        rows[...] = table[model_index].reshape(rows.shape)
    template = jobs[idx[0]].model
    nq, nv = template.nq, template.nv
    control = engine.staging("control")
    qfrc = engine.staging("qfrc") if getattr(jobs[idx[0]], "qfrc_applied", None) is not None else None

    def fill(worlds: range) -> None:
        for w in worlds:
            _fill_rows(control[w], jobs[padded[w]].control)
            if qfrc is not None:
                _fill_rows(qfrc[w], jobs[padded[w]].qfrc_applied)

    # numpy's casting copies release the GIL: large batches fill on several host threads
    threads = min(_FILL_THREADS, os.cpu_count() or 1, max(1, control.size // _FILL_VALUES_PER_THREAD))
    if threads > 1:
        from concurrent.futures import ThreadPoolExecutor  # noqa: PLC0415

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


def _fill_plans(plans, idx: list[int], jobs, engine: _Engine) -> None:
    """The reduced-mode inputs of the staging slot: sum and frame slots, reference frames, windows."""
    cum_slot, frame_slot = engine.staging("cum_slot"), engine.staging("frame_slot")
    ref_qpos, window, coef = engine.staging("ref_qpos"), engine.staging("window"), engine.staging("window_coef")
    cum_slot.fill(-1)
    frame_slot.fill(-1)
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
        window[w, :plan.window.shape[0]] = plan.window
        coef[w, :plan.window_coef.shape[0]] = plan.window_coef


# ---- entry points ------------------------------------------------------------------------------
def prepare_items(items: Sequence[tuple], config, workers: int | None = None) -> list:
    """``tracking.rollout.Prepared`` of every (motion, identity) pair (``Tracker.prepare_many``:
    one body and one compiled humanoid per identity, ``workers`` processes)."""
    from tracking.rollout import Tracker  # noqa: PLC0415

    tracker = Tracker(config, backend="mujoco")  # its preparation only; nothing runs on its backend
    return tracker.prepare_many(items, workers)


def track(items: Sequence[tuple], config=None, *, options: WarpOptions | None = None,
          progress: Callable[[int], None] | None = None, backend: WarpBackend | None = None) -> list:
    """``tracking.rollout.track`` on MuJoCo Warp: one ``TrackResult`` per (motion, identity) pair,
    in order, through the device-reduced path."""
    from tracking.controller import TrackConfig  # noqa: PLC0415

    config = (config or TrackConfig()).validate()
    runner = backend or WarpBackend(options, max_speed=config.max_speed)
    prepared = prepare_items(items, config)
    return track_prepared(prepared, config, runner, progress)


def track_prepared(prepared: Sequence, config, runner: WarpBackend,
                   progress: Callable[[int], None] | None = None) -> list:
    """TrackResults of already prepared items (``prepare_items``) on ``runner``, in order. Each
    batch is evaluated on a worker thread while the device simulates the next one."""
    from concurrent.futures import ThreadPoolExecutor  # noqa: PLC0415

    from tracking.metrics import failed_result  # noqa: PLC0415

    results: list = [None] * len(prepared)
    runnable = [k for k, p in enumerate(prepared) if p.job is not None]
    for k, p in enumerate(prepared):
        if p.job is None:
            results[k] = failed_result(p, config, "non-finite controls or initial state (reference has NaN/inf)",
                                       backend="warp")
            if progress is not None:
                progress(1)

    config_dict = config.to_dict()

    def evaluate_batch(idx: list[int], reduced: Reduced) -> None:
        items = [runnable[i] for i in idx]
        for k, result in zip(items, evaluate_reduced_batch([prepared[k] for k in items], reduced, config,
                                                           config_dict=config_dict)):
            results[k] = result

    jobs = [prepared[k].job for k in runnable]
    plans = [frame_plan(prepared[k]) for k in runnable]
    with ThreadPoolExecutor(max_workers=1) as worker:
        pending = []
        for idx, reduced in runner.iter_reduced(jobs, plans, progress):
            pending.append(worker.submit(evaluate_batch, idx, reduced))
        for future in pending:
            future.result()
    return results
