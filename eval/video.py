"""Short animations of simulated vs reference motion (MuJoCo offscreen renderer -> GIF)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from humos_sim.body import Body, Identity, load_body
from humos_sim.constants import LEARNING_FPS
from humos_sim.io import atomic_write_bytes
from mjcf.humanoid import compile_humanoid
from mjcf.render import render_frames
from tracking.result import TrackResult


def write_side_by_side_gif(body: Body, sim_qpos: np.ndarray, ref_qpos: np.ndarray, path: str | Path,
                           fps: float = 20.0, width: int = 240, height: int = 320) -> Path:
    """GIF with the simulated humanoid on the left and the reference on the right."""
    return write_panels_gif(body, [sim_qpos, ref_qpos], path, fps, width, height)


def write_panels_gif(body, panels: list[np.ndarray], path: str | Path, fps: float = 20.0, width: int = 240,
                     height: int = 320) -> Path:
    """GIF of the body's humanoid in several configurations side by side: panel k (left to right)
    plays ``panels[k]`` (F, >= nq) qpos rows, all of F frames."""
    from PIL import Image  # noqa: PLC0415  (a matplotlib dependency)

    _, model = compile_humanoid(body)
    nq = model.nq
    rendered = [render_frames(model, np.asarray(q)[:, :nq], width, height) for q in panels]
    frames = [Image.fromarray(np.concatenate(row, axis=1)) for row in zip(*rendered)]
    buf = io.BytesIO()
    frames[0].save(buf, format="GIF", save_all=True, append_images=frames[1:],
                   duration=int(round(1000.0 / fps)), loop=0)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def write_track_gif(result: TrackResult, path: str | Path, body: Body | None = None) -> Path:
    """``write_side_by_side_gif`` of a ``TrackResult`` (simulated vs reference) at its frame rate;
    ``body`` defaults to the result's identity."""
    times = np.asarray(result.arrays["frame_times"])
    fps = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else LEARNING_FPS
    if body is None:
        body = load_body(Identity.from_dict(result.identity))
    return write_side_by_side_gif(body, result.arrays["qpos"], result.arrays["ref_qpos"], path, fps=fps)
