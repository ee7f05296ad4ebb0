import numpy as np
import pytest
import torch
from torch import nn

from humos_sim.body.identity import Identity
from humos_sim.data.preprocess import resample
from humos_sim.data.rotations import rot_z
from humos_sim.errors import InputError
from humos_sim.model.config import get_config
from humos_sim.model.cvae import HumosCVAE, LatentDistribution
from humos_sim.model.inference import identity_tensor, load_model, retarget, sample, window_starts
from humos_sim.model.weights import model_payload
from humos_sim.train.checkpoint import atomic_save
from humos_sim.train.synthetic import synthetic_motions


class PassThrough(nn.Module):
    """A 'model' whose decode(encode(x)) == x: isolates the windowing of ``retarget``."""

    def __init__(self):
        super().__init__()
        self.dummy = nn.Parameter(torch.zeros(1))

    def encode(self, features, identity, sample=True):
        return LatentDistribution(features, features, features)

    def decode(self, z, identity, frames):
        assert z.shape[1] == frames
        return z


def _walk(frames=50, fps=20.0):
    motion = synthetic_motions(1, frames, fps, seed=3)[0]
    turn = rot_z(0.7)
    rot = motion.rotations.copy()
    rot[:, 0] = turn @ rot[:, 0]
    return motion.replace(root_translation=motion.root_translation @ turn.T + [1.0, -2.0, 0.0], rotations=rot)


@pytest.mark.parametrize("window", [None, 0, 7])
def test_retarget_windows_reassemble_the_motion(window):
    cfg = get_config("tiny")  # clip_frames 16: 50 frames -> 4 windows, the last padded
    motion = _walk()
    out = retarget(PassThrough(), cfg, motion, Identity.preset("tall-male"), window=window)
    assert out.num_frames == motion.num_frames and out.fps == cfg.data.fps
    assert out.source_identity == Identity.preset("tall-male")
    np.testing.assert_allclose(out.root_translation, motion.root_translation, atol=1e-5)
    np.testing.assert_allclose(out.rotations, motion.rotations, atol=1e-5)


@pytest.mark.parametrize("total, frames, overlap, starts", [
    (50, 16, 4, [0, 12, 24, 34]), (16, 16, 4, [0]), (10, 16, 4, [0]), (17, 16, 0, [0, 1]),
])
def test_window_starts_cover_the_motion(total, frames, overlap, starts):
    assert window_starts(total, frames, overlap) == starts


class WindowOffset(PassThrough):
    """Decodes each window shifted up by 0.1 m more than the last: a seam at every window."""

    calls = 0

    def decode(self, z, identity, frames):
        WindowOffset.calls += 1
        out = z.clone()
        out[..., 2] += 0.1 * WindowOffset.calls
        return out


def test_retarget_cross_fades_overlapping_windows():
    cfg = get_config("tiny")  # 16-frame windows
    motion = _walk()
    WindowOffset.calls = 0
    hard = retarget(WindowOffset(), cfg, motion, Identity.preset("tall-male"), overlap=0)
    WindowOffset.calls = 0
    soft = retarget(WindowOffset(), cfg, motion, Identity.preset("tall-male"), overlap=4)
    lift = lambda out: np.abs(np.diff(out.root_translation[:, 2] - motion.root_translation[:, 2]))  # noqa: E731
    assert lift(hard).max() == pytest.approx(0.1, abs=1e-5)  # a 10 cm jump at each seam
    assert lift(soft).max() <= 0.1 / 5 + 1e-6  # spread over the (at least) 4 shared frames
    with pytest.raises(InputError, match="overlap"):
        retarget(PassThrough(), cfg, motion, Identity.preset("tall-male"), overlap=16)


def test_retarget_resamples_to_the_model_rate():
    motion = _walk(frames=61, fps=30.0)
    out = retarget(PassThrough(), get_config("tiny"), motion, Identity.preset("adult-female"))
    assert out.num_frames == resample(motion, 20.0).num_frames


def test_sample_and_identity_checks(tmp_path):
    cfg = get_config("tiny")
    torch.manual_seed(0)
    model = HumosCVAE(cfg.model)
    path = tmp_path / "model.pt"
    atomic_save(model_payload(cfg.to_dict(), model.state_dict(), 7), path)
    loaded, loaded_cfg, step = load_model(path)
    assert step == 7 and loaded_cfg == cfg and not loaded.training
    motions = sample(loaded, loaded_cfg, Identity.preset("heavy-male"), frames=12, count=2)
    assert [m.num_frames for m in motions] == [12, 12]
    assert not np.allclose(motions[0].root_translation, motions[1].root_translation)
    again = sample(loaded, loaded_cfg, Identity.preset("heavy-male"), frames=12, count=2)
    np.testing.assert_array_equal(again[0].rotations, motions[0].rotations)
    smpl = Identity(backend="smpl", betas=(0.0,) * 10, gender="male")
    with pytest.raises(InputError, match="conditioned on 6"):
        identity_tensor(smpl, cfg, "cpu")


def test_load_model_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_model(tmp_path / "none.pt")
    bad = tmp_path / "bad.pt"
    torch.save({"something": 1}, bad)
    with pytest.raises(InputError, match="not a usable"):
        load_model(bad)
