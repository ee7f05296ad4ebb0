"""Using a trained c-VAE: load it, retarget a Motion to an identity, sample motions.

Retargeting (HUMOS Fig. 2, inference): the motion is resampled to the model's frame rate and
cut into overlapping windows of the training length T; each window is canonicalised
(first-frame heading and root x, y removed, as in training), encoded with the source identity
(z = μ unless ``sample``), decoded with the target identity, and moved back to where the
window was; the output cross-fades between windows where they overlap. A motion shorter than T
is padded and the padding dropped, so the output has as many frames as the resampled input.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import torch

import humos_sim
from humos_sim.body.identity import Identity
from humos_sim.data.features import features_to_motion, motion_to_features
from humos_sim.data.motion import Motion
from humos_sim.data.preprocess import canonicalize, heading_angle, pad_to_length, resample
from humos_sim.data.rotations import matrix_slerp, rot_z
from humos_sim.errors import InputError
from humos_sim.model.config import HumosConfig
from humos_sim.model.cvae import HumosCVAE
from humos_sim.model.weights import read_model_file

DEMO_MODEL_FILE = Path(humos_sim.__file__).parent / "assets" / "humos-demo-small.pt"
"""Where the shipped demo model lives (``demo-small`` config; README, "The HUMOS model and its demo checkpoint")."""
CHECKPOINT_ENV = "HUMOS_SIM_CHECKPOINT"  # overrides the default model file
DEFAULT_SOURCE_PRESET = "adult-male"  # source identity of motions without one (our choice: the default body)


def default_model_file() -> Path:
    """$HUMOS_SIM_CHECKPOINT, else the shipped demo model."""
    return Path(os.environ.get(CHECKPOINT_ENV, DEMO_MODEL_FILE))


def load_model(path: str | os.PathLike | None = None, device: str | torch.device = "cpu"):
    """(model in eval mode, its HumosConfig, training step) from a run's weights-only ``model.pt``
    (not a training checkpoint); ``None`` loads :func:`default_model_file`. Bad files raise
    ``InputError``."""
    path = Path(path) if path is not None else default_model_file()
    if not path.is_file():
        hint = ("" if path != DEMO_MODEL_FILE else
                " (the demo model is not installed: train one with `humos-sim train --config demo-small`)")
        raise InputError(f"checkpoint {str(path)!r} does not exist{hint}")
    try:
        data = read_model_file(path)
        config = HumosConfig.from_dict(data["config"])
        model = HumosCVAE(config.model)
        model.load_state_dict(data["model"])
    except (ValueError, RuntimeError, KeyError, EOFError, pickle.UnpicklingError) as exc:
        raise InputError(f"checkpoint {str(path)!r} is not a usable humos-sim model: {exc}") from None
    return model.to(device).eval(), config, data["step"]


def identity_tensor(identity: Identity, config: HumosConfig, device) -> torch.Tensor:
    """[1, D] conditioning vector, checked against the model's identity size."""
    vector = identity.vector()
    if len(vector) != config.model.identity_dim:
        raise InputError(
            f"identity {identity.label!r} has {len(vector)} values ({identity.backend}); this model is "
            f"conditioned on {config.model.identity_dim}")
    return torch.tensor([vector], dtype=torch.float32, device=device)


def _window_transform(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """(turn, offset) that canonicalisation applies: root' = (root - offset) turn^T."""
    turn = rot_z(-heading_angle(motion.rotations[0, 0]))
    offset = np.array([motion.root_translation[0, 0], motion.root_translation[0, 1], 0.0])
    return turn, offset


def window_starts(total: int, frames: int, overlap: int) -> list[int]:
    """First frames of the windows that cover ``total`` frames: every ``frames - overlap``,
    the last one moved back to end on the last frame (no padding unless ``total < frames``)."""
    if total <= frames:
        return [0]
    stride = frames - overlap
    starts = list(range(0, total - frames, stride))
    return starts + [total - frames]


def _blend_into(roots: np.ndarray, rots: np.ndarray, start: int, done: int, root: np.ndarray,
                rot: np.ndarray) -> None:
    """Write a window's frames from ``start`` on; frames ``start..done-1`` were written by the
    previous window and are cross-faded (linear root, geodesic rotations) from it to this one."""
    shared = done - start
    if shared > 0:
        t = np.arange(1, shared + 1) / (shared + 1)
        roots[start:done] = (1 - t[:, None]) * roots[start:done] + t[:, None] * root[:shared]
        rots[start:done] = matrix_slerp(rots[start:done], rot[:shared], t[:, None])
    roots[done:start + len(root)] = root[shared:]
    rots[done:start + len(rot)] = rot[shared:]


@torch.no_grad()
def retarget(model: HumosCVAE, config: HumosConfig, motion: Motion, target: Identity,
             source: Identity | None = None, *, sample: bool = False, window: int | None = None,
             overlap: int | None = None) -> Motion:
    """``motion`` as performed by ``target`` (see the module docstring).

    ``source`` defaults to the motion's ``source_identity``, else the adult-male preset.
    ``window`` frames per pass (default: the training clip length; 0 = the whole motion);
    consecutive windows share ``overlap`` frames (default: a quarter of the window), over
    which the output cross-fades from one window's decode to the next, so there is no seam.
    """
    device = next(model.parameters()).device
    source = source or motion.source_identity or Identity.preset(DEFAULT_SOURCE_PRESET)
    ident_a = identity_tensor(source, config, device)
    ident_b = identity_tensor(target, config, device)
    fps = config.data.fps
    motion = resample(motion, fps)
    frames = config.data.clip_frames if window is None else int(window)
    if frames < 0:
        raise InputError(f"field 'window': expected >= 0 frames, got {frames}")
    total = motion.num_frames
    frames = max(frames or total, 2)
    overlap = frames // 4 if overlap is None else int(overlap)
    if not 0 <= overlap < frames:
        raise InputError(f"field 'overlap': expected 0 <= overlap < window ({frames}), got {overlap}")
    roots = np.zeros((total, 3))
    rots = np.zeros((total, *motion.rotations.shape[1:]))
    done = 0
    for start in window_starts(total, frames, overlap):
        stop = min(start + frames, total)
        part = motion.replace(root_translation=motion.root_translation[start:stop],
                              rotations=motion.rotations[start:stop])
        turn, offset = _window_transform(part)
        canon = pad_to_length(canonicalize(part), frames)
        feats = torch.as_tensor(motion_to_features(canon), dtype=torch.float32, device=device)
        latent = model.encode(feats[None], ident_a, sample=sample)
        out = features_to_motion(model.decode(latent.z, ident_b, frames)[0].double(), fps)
        rot = out.rotations[:stop - start].copy()
        rot[:, 0] = turn.T @ rot[:, 0]
        _blend_into(roots, rots, start, done, out.root_translation[:stop - start] @ turn + offset, rot)
        done = stop
    return Motion(root_translation=roots, rotations=rots, fps=fps,
                  name=f"{motion.name}->{target.label}", source_identity=target)


@torch.no_grad()
def sample(model: HumosCVAE, config: HumosConfig, identity: Identity, frames: int | None = None,
           *, seed: int = 0, count: int = 1) -> list[Motion]:
    """``count`` motions of ``identity`` decoded from z ~ N(0, I) (HUMOS §3.5)."""
    frames = int(frames or config.data.clip_frames)
    if frames < 2:
        raise InputError(f"field 'frames': expected at least 2, got {frames}")
    if count < 1:
        raise InputError(f"field 'count': expected at least 1, got {count}")
    device = next(model.parameters()).device
    generator = torch.Generator().manual_seed(int(seed))
    z = torch.randn(count, config.model.latent_dim, generator=generator).to(device)
    ident = identity_tensor(identity, config, device).expand(count, -1)
    feats = model.decode(z, ident, frames).double()
    return [features_to_motion(f, config.data.fps, name=f"sample-{identity.label}-{seed}-{i}",
                               source_identity=identity) for i, f in enumerate(feats)]
