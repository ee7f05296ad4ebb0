"""ProjectionResult: the outcome of projecting one motion onto what one identity can perform.

It holds the ``TrackResult`` of the optimised controls played open loop through track's own path
(success and failure reason by track's rules, MPJPE, ground wrench and simulated CoP per frame),
the realised motion as a ``Motion``, the controls, how far the realised motion departs from the
reference (the correction) and the compute the search spent.

Files, all written atomically, beside each other for a stem ``S``: ``S.npz`` (controls, knots,
per-frame correction, and as JSON under ``meta`` the summary), ``S.json`` (the summary),
``S_track.npz`` + ``S_track.json`` (``TrackResult.save``) and ``S_motion.npz`` (the realised motion,
``Motion.save``: what ``humos-sim metrics``, ``crosscheck``, ``evaluate`` and ``motion convert``
read). ``ProjectionResult.load(S.npz)`` reads them back without pickle.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from humos_sim.data.motion import Motion, write_atomic
from mjcf.convert import qpos_to_rotations
from tracking.result import TrackResult, read_result_npz

FORMAT = "humos-sim-projection"
VERSION = 1

CORRECTION_ARRAYS: dict[str, str] = {
    "hinge_deviation_rad": "(F,) mean |realised - reference| hinge angle (rad)",
    "root_deviation_m": "(F,) distance of the realised pelvis from the reference's (m)",
    "root_rotation_deviation_rad": "(F,) angle between the realised and reference pelvis orientation (rad)",
}
"""Per-frame correction arrays of a ProjectionResult (at the reference frames)."""


def correction(track: TrackResult) -> dict[str, np.ndarray]:
    """The ``CORRECTION_ARRAYS`` of a track result's simulated vs reference configurations."""
    qpos, ref = np.asarray(track.arrays["qpos"]), np.asarray(track.arrays["ref_qpos"])
    dot = np.abs(np.sum(qpos[:, 3:7] * ref[:, 3:7], axis=1))
    return {
        "hinge_deviation_rad": np.asarray(track.arrays["hinge_error_rad"]).mean(axis=1),
        "root_deviation_m": np.linalg.norm(qpos[:, :3] - ref[:, :3], axis=1),
        "root_rotation_deviation_rad": 2 * np.arccos(np.clip(dot, 0.0, 1.0)),
    }


def realised_motion(track: TrackResult, source: Motion, ground_offset: float) -> Motion | None:
    """The simulated configurations at the reference frames as a Motion at the source's frame
    rate, in the source's coordinates (the reference's grounding shift ``ground_offset`` (m)
    undone). Frames after a divergence (non-finite) hold the last finite one; None when no frame
    is finite."""
    qpos = np.asarray(track.arrays["qpos"], dtype=np.float64).copy()
    finite = np.isfinite(qpos).all(axis=1)
    if not finite.any():
        return None
    last = np.maximum.accumulate(np.where(finite, np.arange(len(qpos)), 0))
    qpos = qpos[last]
    root, rotations = qpos_to_rotations(qpos)
    root[:, 2] -= ground_offset
    return Motion(root, rotations, fps=source.fps, name=f"{source.name}:projected",
                  source_identity=source.source_identity)


def _json_number(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


@dataclasses.dataclass(frozen=True, eq=False)
class ProjectionResult:
    """One (motion, identity) projection."""

    track: TrackResult
    """The optimised controls played open loop (``Tracker.run``): track's metrics and arrays."""
    motion: Motion | None
    """The realised motion (None when the simulation never produced a finite frame)."""
    control: np.ndarray
    """(nstep, ncontrol) optimised controls (``tracking.controller.control_spec`` layout)."""
    knot_offsets: np.ndarray
    """(nknot, 63) PD-target offsets at the knots (rad)."""
    knot_steps: np.ndarray
    """(nknot,) physics step of each knot."""
    correction: dict
    """Per-frame arrays, ``CORRECTION_ARRAYS``."""
    compute: dict
    """``rollouts``, ``physics_steps``, ``wall_s`` of the search, ``seconds_per_motion_second``
    (wall_s / duration), ``stopped_at_s`` (the committed body fell there and the search stopped;
    None), ``backtracks`` (``ProjectionConfig.backtracks`` the search used)."""
    config: dict
    """``ProjectionConfig.to_dict()``."""

    @property
    def success(self) -> bool:
        return self.track.success

    @classmethod
    def of(cls, track: TrackResult, prepared, source: Motion, plan, config) -> "ProjectionResult":
        """Assemble from the final ``TrackResult``, the ``Prepared`` item, its source motion and the
        search's ``Plan`` (None when the item could not be simulated)."""
        ref = prepared.reference
        nknot = 0 if plan is None else len(plan.knot_steps)
        compute = {"rollouts": 0 if plan is None else plan.rollouts,
                   "physics_steps": 0 if plan is None else plan.physics_steps,
                   "wall_s": 0.0 if plan is None else plan.wall_s,
                   "stopped_at_s": None if plan is None or plan.stopped_step is None else plan.stopped_step * ref.dt,
                   "backtracks": 0 if plan is None else plan.backtracks}
        compute["seconds_per_motion_second"] = compute["wall_s"] / ref.duration
        control = np.zeros((0, 0)) if plan is None else plan.control
        return cls(track=track, motion=realised_motion(track, source, ref.ground_offset), control=control,
                   knot_offsets=np.zeros((nknot, 0)) if plan is None else plan.knot_offsets,
                   knot_steps=np.zeros(0, dtype=np.int64) if plan is None else plan.knot_steps,
                   correction=correction(track), compute=compute, config=config.to_dict())

    def summary_dict(self) -> dict:
        """The JSON summary: the track summary, the overall correction, compute and config."""
        overall = {f"{k}_mean": _json_number(float(np.nanmean(v))) if np.isfinite(v).any() else None
                   for k, v in self.correction.items()}
        return {"format": FORMAT, "version": VERSION, "track": self.track.summary_dict(),
                "correction": overall, "compute": self.compute, "projection_config": self.config}

    def item_dict(self) -> dict:
        """The CLI's per-item JSON: track's item fields plus the correction and compute."""
        summary = self.summary_dict()
        return {**self.track.item_dict(), "hinge_deviation_deg_mean": _degrees(summary["correction"]),
                "root_deviation_mm_mean": _millimetres(summary["correction"]),
                "seconds_per_motion_second": self.compute["seconds_per_motion_second"],
                "rollouts": self.compute["rollouts"], "physics_steps": self.compute["physics_steps"]}

    # ---- files ---------------------------------------------------------------------------------
    def save(self, stem: str | Path) -> dict[str, Path]:
        """Write the files of the module docstring; returns them by role."""
        stem = Path(stem)
        paths = {"result": stem.with_name(stem.name + ".npz"), "summary": stem.with_name(stem.name + ".json")}
        track_npz, track_json = self.track.save(stem.with_name(stem.name + "_track"))
        paths.update(track=track_npz, track_summary=track_json)
        if self.motion is not None:
            paths["motion"] = self.motion.save(stem.with_name(stem.name + "_motion.npz"))
        summary = self.summary_dict()
        arrays = {"control": self.control, "knot_offsets": self.knot_offsets, "knot_steps": self.knot_steps,
                  **self.correction, "meta": np.array(json.dumps(summary))}
        write_atomic(paths["result"], lambda f: np.savez_compressed(f, **arrays))
        write_atomic(paths["summary"], lambda f: f.write(json.dumps(summary, indent=2).encode()))
        return paths

    @classmethod
    def load(cls, path: str | Path) -> "ProjectionResult":
        """Read ``S.npz`` written by ``save`` with its ``S_track.npz`` and ``S_motion.npz``."""
        path = Path(path)
        arrays, meta = read_result_npz(path, "projection result", FORMAT)
        stem = path.with_suffix("")
        track = TrackResult.load(stem.with_name(stem.name + "_track.npz"))
        motion_path = stem.with_name(stem.name + "_motion.npz")
        motion = Motion.load(motion_path) if motion_path.is_file() else None
        return cls(track=track, motion=motion, control=arrays["control"], knot_offsets=arrays["knot_offsets"],
                   knot_steps=arrays["knot_steps"], correction={k: arrays[k] for k in CORRECTION_ARRAYS},
                   compute=meta["compute"], config=meta["projection_config"])


def _degrees(overall: dict):
    value = overall.get("hinge_deviation_rad_mean")
    return None if value is None else math.degrees(value)


def _millimetres(overall: dict):
    value = overall.get("root_deviation_m_mean")
    return None if value is None else 1e3 * value
