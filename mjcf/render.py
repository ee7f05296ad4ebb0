"""Offscreen pictures of humanoids (MuJoCo ``Renderer``; set MUJOCO_GL=egl or osmesa headless)."""

from __future__ import annotations

import mujoco
import numpy as np

LOOKAT_HEIGHT = 0.9  # m, ours: about an adult's pelvis height, keeps the whole body in view


def render_frames(model: mujoco.MjModel, qpos: np.ndarray, width: int = 320, height: int = 480,
                  distance: float = 3.2, azimuth: float = 90.0, elevation: float = -10.0) -> np.ndarray:
    """RGB images (N, H, W, 3) of the model at each row of ``qpos`` (N, nq); the camera tracks
    the pelvis from the front (the body faces -Y)."""
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth - 180.0, elevation
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for q in np.atleast_2d(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            cam.lookat[:] = [q[0], q[1], LOOKAT_HEIGHT]
            renderer.update_scene(data, camera=cam)
            frames.append(renderer.render().copy())
    return np.stack(frames)
