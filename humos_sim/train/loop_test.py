"""Training acceptance tests on the CPU with the ``tiny`` config (synthetic body and clips)."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from humos_sim.errors import InputError
from humos_sim.model.config import get_config
from humos_sim.model.cvae import HumosCVAE
from humos_sim.model.inference import load_model
from humos_sim.train import checkpoint as ckpt
from humos_sim.train.data import build_clip_set
from humos_sim.train.features import feature_codec
from humos_sim.train.loop import RunOptions, deterministic_mode, train
from humos_sim.train.losses import TargetBodies, cycle_loss, physics_terms
from humos_sim.train.synthetic import SyntheticPoser

REPO = Path(__file__).resolve().parents[2]
OVERFIT_STEPS = 800  # bounded: ~20 s on one CPU core (the slide term settles last)
SHORT = [0.0, 2 / 3, 0.5, 0.5, 0.1, 0.5]  # anny phenotypes, height 0.1
TALL = [0.0, 2 / 3, 0.5, 0.5, 0.9, 0.5]


def _rows(run_dir):
    with open(Path(run_dir) / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def overfit(tmp_path_factory):
    """The tiny config trained on one clip."""
    cfg = get_config("tiny", ["train.checkpoint_every=1000"])
    clips = build_clip_set(cfg.data).subset([0])
    out = tmp_path_factory.mktemp("overfit")
    result = train(cfg, RunOptions(out_dir=out, steps=OVERFIT_STEPS, progress=False), clips=clips)
    return cfg, clips, out, result


def test_overfitting_one_clip_cuts_the_loss_by_90_percent(overfit):
    _, _, out, result = overfit
    rows = _rows(out)
    assert result.step == OVERFIT_STEPS and len(rows) == OVERFIT_STEPS
    first = float(rows[0]["total"])
    last = sum(float(r["total"]) for r in rows[-10:]) / 10
    assert last <= 0.1 * first, (first, last)


def _cycle_error(model, clips):
    feats = clips.features
    ident = clips.identities.float()
    with torch.no_grad():
        z = model.encode(feats, ident, sample=False).mu
        ab = model.decode(z, torch.tensor([TALL] * len(feats)), feats.shape[1])
        aa = model.decode(model.encode(ab, torch.tensor([TALL] * len(feats)), sample=False).mu, ident,
                          feats.shape[1])
    return float(cycle_loss(aa, feats, feature_codec())["cycle"])


def test_target_identity_changes_the_motion_and_training_beats_no_training(overfit):
    cfg, clips, out, _ = overfit
    model, _, _ = load_model(out / "model.pt")
    feats, ident = clips.features, clips.identities.float()
    bodies = TargetBodies(pose_fn=SyntheticPoser())
    with torch.no_grad():
        z = model.encode(feats, ident, sample=False).mu
        decoded = {}
        for name, target in (("short", SHORT), ("tall", TALL)):
            target = torch.tensor([target])
            decoded[name] = model.decode(z, target, feats.shape[1])
            fitted = physics_terms(decoded[name], feature_codec(), clips.fps, cfg.loss, bodies, target, None)
            copied = physics_terms(feats, feature_codec(), clips.fps, cfg.loss, bodies, target, None)
            # The motion decoded for body B suits B far better than the source motion copied onto it.
            assert fitted["physics"] < 0.5 * copied["physics"], (name, fitted, copied)
    # Only the identity changed, and the decoded motions differ (neither is a copy of the other
    # nor of the source): the taller body's pelvis is higher.
    assert (decoded["tall"][..., 2] - decoded["short"][..., 2]).mean() > 0.02
    assert not torch.allclose(decoded["tall"], feats, atol=1e-2)
    torch.manual_seed(0)
    untrained = HumosCVAE(cfg.model)
    untrained.load_state_dict({**untrained.state_dict(), "feature_mean": model.feature_mean,
                               "feature_std": model.feature_std})
    untrained.eval()
    assert _cycle_error(model, clips) < 0.5 * _cycle_error(untrained, clips)


def test_resume_in_process_matches_an_uninterrupted_run(tmp_path):
    cfg = get_config("tiny", ["train.checkpoint_every=5"])
    straight = train(cfg, RunOptions(out_dir=tmp_path / "a", steps=10, progress=False, deterministic=True))
    train(cfg, RunOptions(out_dir=tmp_path / "b", steps=5, progress=False, deterministic=True))
    resumed = train(cfg, RunOptions(out_dir=tmp_path / "b", steps=10, progress=False, deterministic=True,
                                    resume=True))
    _assert_same_checkpoint(straight.checkpoint, resumed.checkpoint)
    rows = _rows(tmp_path / "b")
    assert [int(r["step"]) for r in rows] == list(range(1, 11))
    assert [r["total"] for r in rows] == [r["total"] for r in _rows(tmp_path / "a")]


def test_existing_runs_need_resume(tmp_path):
    cfg = get_config("tiny")
    train(cfg, RunOptions(out_dir=tmp_path, steps=2, progress=False))
    with pytest.raises(InputError, match="--resume"):
        train(cfg, RunOptions(out_dir=tmp_path, steps=4, progress=False))
    with pytest.raises(InputError, match="model config"):
        train(get_config("tiny", ["model.latent_dim=16"]), RunOptions(out_dir=tmp_path, steps=4, progress=False,
                                                                       resume=True))


def _assert_same_checkpoint(path_a, path_b):
    a, b = ckpt.load_checkpoint(path_a), ckpt.load_checkpoint(path_b)
    assert a["step"] == b["step"]
    assert a["model"].keys() == b["model"].keys()
    for key in a["model"]:
        assert torch.equal(a["model"][key], b["model"][key]), key
    for key, value in a["optimizer"]["state"].items():
        for name, tensor in value.items():
            assert torch.equal(tensor, b["optimizer"]["state"][key][name]), (key, name)
    assert a["scheduler"] == b["scheduler"] and a["data_order"] == b["data_order"]
    for ra, rb in zip(a["rng"], b["rng"]):
        assert torch.equal(ra["torch"], rb["torch"])
        assert ra["python"] == rb["python"]
        assert all((x == y).all() if hasattr(x, "all") else x == y for x, y in zip(ra["numpy"], rb["numpy"]))


def _cli(out, steps, *extra):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "humos_sim.cli", "train", "--config", "tiny", "--set", "train.checkpoint_every=5",
           "--out", str(out), "--steps", str(steps), "--deterministic", "--no-progress", "--device", "cpu", *extra]
    return cmd, env


def test_kill_9_then_resume_equals_an_uninterrupted_run(tmp_path):
    victim = tmp_path / "killed"
    cmd, env = _cli(victim, 100_000)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 40
        while not ckpt.list_checkpoints(victim):
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no checkpoint within 40 s"
            time.sleep(0.05)
        time.sleep(0.3)  # well into the steps after the first checkpoint
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    resume_step = ckpt.list_checkpoints(victim)[-1][0]
    target = resume_step + 10
    subprocess.run(_cli(victim, target, "--resume")[0], env=env, check=True, capture_output=True)
    straight = tmp_path / "straight"
    subprocess.run(_cli(straight, target)[0], env=env, check=True, capture_output=True)
    for step in (resume_step + 5, target):
        _assert_same_checkpoint(ckpt.checkpoint_path(straight, step), ckpt.checkpoint_path(victim, step))
    assert [int(r["step"]) for r in _rows(victim)] == list(range(1, target + 1))


def test_time_limit_stops_with_a_checkpoint(tmp_path):
    result = train(get_config("tiny"), RunOptions(out_dir=tmp_path, steps=1000, progress=False, time_limit_s=1e-6))
    assert result.step == 1 and result.checkpoint == ckpt.checkpoint_path(tmp_path, 1)


def test_a_bank_of_target_bodies_trains(tmp_path):
    cfg = get_config("tiny", ["target.bank_size=10"])  # 8 presets + 2 drawn adults
    result = train(cfg, RunOptions(out_dir=tmp_path, steps=3, progress=False))
    assert result.step == 3 and float(result.last_metrics["physics"]) > 0


def test_deterministic_mode_restores_torch_flags():
    before = torch.are_deterministic_algorithms_enabled()
    with deterministic_mode(not before):
        assert torch.are_deterministic_algorithms_enabled() is (not before)
    assert torch.are_deterministic_algorithms_enabled() is before


def test_reconstruction_term_keeps_training_off_the_mean_pose(tmp_path):
    """On several distinct clips the cycle alone sits at the clips' mean pose; with the
    auto-encoding term (loss.recon) the model reconstructs them clearly better than it."""
    cfg = get_config("tiny", ["train.checkpoint_every=1000", "loss.recon=1"])
    clips = build_clip_set(cfg.data)
    assert len(clips) >= 4
    train(cfg, RunOptions(out_dir=tmp_path, steps=300, progress=False), clips=clips)
    model, _, _ = load_model(tmp_path / "model.pt")
    feats, ident = clips.features, clips.identities.float()
    with torch.no_grad():
        rec = model.decode(model.encode(feats, ident, sample=False).mu, ident, feats.shape[1])
    mean_pose = feats.mean((0, 1), keepdim=True).expand_as(feats)
    codec = feature_codec()
    assert cycle_loss(rec, feats, codec)["cycle"] < 0.75 * cycle_loss(mean_pose, feats, codec)["cycle"]
