"""``humos-sim demo``: the end-to-end demo on the embedded default data.

Vendored DeepMimic clips x diverse identities x all methods (Simple, Simple-G and HUMOS
with the shipped checkpoint when it is installed): kinematic metrics, PD tracking in
MuJoCo, the analytic-vs-simulator cross-check, tables and ``report.html`` under ``--out``.
"""

from __future__ import annotations

import dataclasses

from eval.crosscheck import crosscheck, simulate, smooth_resample
from eval.plots import plot_crosscheck
from eval.video import write_panels_gif, write_track_gif
from humos_sim.body import load_body
from humos_sim.data import load_motion
from humos_sim.data.preprocess import ground, resample
from humos_sim.model.inference import default_model_file
from tracking import TrackConfig, Tracker
from tracking.projection import Projector
from tracking.projection_config import ProjectionConfig

DEMO_CLIPS = ("deepmimic:walk", "deepmimic:run", "deepmimic:jump", "deepmimic:kick", "deepmimic:punch",
              "deepmimic:spin", "deepmimic:dance_a", "deepmimic:walker/turn_left0")
QUICK_CLIPS = ("deepmimic:walk", "deepmimic:run")
DEMO_IDENTITIES = ("adult-male", "adult-female", "tall-male", "short-female", "heavy-male")
QUICK_IDENTITIES = ("adult-female", "heavy-male")
DEMO_SECONDS = 3.0  # ours: clip length cap, keeps the full demo within ~5 min on 2 cores
QUICK_SECONDS = 1.0  # ours: CI's demo (< 1 min)
CROSSCHECK_FPS = 250.0  # the crosscheck CLI's default time base (frames on 2 ms physics steps)
VIDEO_FPS = 20.0  # HUMOS's learning frame rate (§4.1): the tracked clips are at 20 fps
PROJECTION_CLIP = "deepmimic:walk"  # 1.27 s on its fitted source identity: open-loop PD falls at 0.77 s
# ours: samples x rounds for CI's demo (measured, 0.05 s knots: 8-21 s on 2 cores, the walk succeeds at 72 mm)
QUICK_PROJECTION_SAMPLES = (16, 2)


def add_arguments(parser) -> None:
    parser.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    parser.add_argument("--quick", action="store_true", help="small version for CI (2 clips x 2 identities)")
    parser.add_argument("--no-sim", action="store_true", help="skip PD tracking")


def demo_methods() -> tuple[str, ...]:
    """Simple, Simple-G, and HUMOS when a model is installed."""
    return ("simple", "simple-g") + (("humos",) if default_model_file().is_file() else ())


def crosscheck_figures(out, clip: str, identity: str, with_sim: bool) -> list:
    """Cross-check plots of one item (250 Hz cubic-spline time base); with ``with_sim`` also C
    and E from an unassisted simulation, and E against C over time."""
    body = load_body(identity)
    motion = ground(smooth_resample(load_motion(clip), CROSSCHECK_FPS), body)
    result = crosscheck(body, motion, sim=simulate(body, motion) if with_sim else None)
    return plot_crosscheck(result, out, "crosscheck", f"{clip} / {identity}")


def tracking_video(out, clip: str, identity: str, seconds: float) -> list:
    """GIF of the assisted simulation (left) next to the reference (right), or [] with a note
    when no offscreen OpenGL is available (MUJOCO_GL=egl or osmesa)."""
    body = load_body(identity)
    motion = resample(load_motion(clip), VIDEO_FPS)
    frames = int(seconds * VIDEO_FPS) + 1
    motion = motion.replace(root_translation=motion.root_translation[:frames], rotations=motion.rotations[:frames])
    result = simulate(body, motion, TrackConfig(assist=True))
    path = out / "tracking.gif"
    write_track_gif(result, path, body)
    return [(path, f"{clip} / {identity}: simulated (left, assisted PD tracking) vs reference (right)")]


def _outcome(metrics) -> str:
    """'succeeds' or the failure's first words, and the MPJPE, of a ClipMetrics."""
    return f"{'succeeds' if metrics.success else metrics.failure_reason.split(':')[0]}, MPJPE {metrics.mpjpe_mm:.0f} mm"


def projection_video(out, quick: bool) -> tuple[list, str]:
    """GIF of the walk on its source identity: reference | open-loop PD | projected (unassisted
    sampling search, ``tracking.projection``), and a note with both outcomes."""
    motion = load_motion(PROJECTION_CLIP)
    config = ProjectionConfig()
    if quick:
        samples, iterations = QUICK_PROJECTION_SAMPLES
        config = dataclasses.replace(config, samples=samples, iterations=iterations)
    projector = Projector(config, TrackConfig(feedforward=True), backend="mujoco")
    projected = projector.project([(motion, motion.source_identity)])[0]
    open_loop = Tracker(TrackConfig(), backend="mujoco").track([(motion, motion.source_identity)])[0]  # track's default
    path = out / "projection.gif"
    write_panels_gif(load_body(motion.source_identity), [projected.track.arrays["ref_qpos"], open_loop.arrays["qpos"],
                     projected.track.arrays["qpos"]], path, fps=motion.fps)
    note = (f"Projection ({PROJECTION_CLIP}, source identity, unassisted, {config.samples} samples x "
            f"{config.iterations} rounds): open-loop PD {_outcome(open_loop.metrics)}; projected "
            f"{_outcome(projected.track.metrics)}, "
            f"{projected.compute['seconds_per_motion_second']:.0f} s per s of motion.")
    return [(path, f"{PROJECTION_CLIP}: reference (left) | open-loop PD (middle) | projected (right)")], note


def run(args) -> int:
    import time  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    from eval.report import write_report  # noqa: PLC0415
    from eval.runner import EvalConfig, run_evaluation  # noqa: PLC0415

    start = time.perf_counter()
    out = Path(args.out)
    config = EvalConfig(
        motions=QUICK_CLIPS if args.quick else DEMO_CLIPS,
        identities=QUICK_IDENTITIES if args.quick else DEMO_IDENTITIES,
        methods=demo_methods(), max_seconds=QUICK_SECONDS if args.quick else DEMO_SECONDS,
        simulate=not args.no_sim,
    ).validate()
    run_evaluation(config, out)
    notes = [f"Clips: {', '.join(config.motions)} (first {config.max_seconds:g} s, 20 fps); identities: "
             f"{', '.join(config.identities)}; methods: {', '.join(config.methods)}.",
             "Dyn. Stability and the ZMP use the six-point segment mass model (the MJCF's); "
             "A = analytic ZMP, B = inverse-dynamics ZMP (mj_inverse), C = simulated CoP, D = HUMOS CoP estimate, "
             "E = A on the simulated motion (E = C is a rigid-body identity: E−C shows the finite differences)."]
    figures = crosscheck_figures(out, "deepmimic:walk", config.identities[0], config.simulate)
    if config.simulate:
        import mujoco  # noqa: PLC0415

        try:
            figures += tracking_video(out, "deepmimic:walk", config.identities[0], config.max_seconds)
            projection, note = projection_video(out, args.quick)
            figures += projection
            notes.append(note)
        except (RuntimeError, mujoco.FatalError) as exc:  # no offscreen OpenGL context here
            notes.append(f"Tracking video skipped: no offscreen OpenGL ({exc}); set MUJOCO_GL=egl or osmesa.")
    report = write_report(out, "humos-sim demo", figures, notes)
    print((out / "tables.md").read_text())
    print(f"report: {report}  ({time.perf_counter() - start:.0f} s)")
    return 0
