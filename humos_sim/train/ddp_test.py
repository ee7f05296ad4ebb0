"""DistributedDataParallel on the CPU: 2 processes, gloo, launched by torchrun."""

import os
import subprocess
import sys
from pathlib import Path

import torch

from humos_sim.train import checkpoint as ckpt
from humos_sim.train.ddp import DistInfo, distributed_session, env_dist_info

REPO = Path(__file__).resolve().parents[2]


def _torchrun(out, steps, *extra):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    for key in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        env.pop(key, None)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           "-m", "humos_sim.cli", "train", "--config", "tiny", "--set", "train.checkpoint_every=3",
           "--out", str(out), "--steps", str(steps), "--deterministic", "--no-progress", "--device", "cpu", *extra]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]


def test_two_gloo_processes_train_and_resume_exactly(tmp_path):
    _torchrun(tmp_path / "straight", 6)
    _torchrun(tmp_path / "resumed", 3)
    _torchrun(tmp_path / "resumed", 6, "--resume")
    a = ckpt.load_checkpoint(ckpt.checkpoint_path(tmp_path / "straight", 6))
    b = ckpt.load_checkpoint(ckpt.checkpoint_path(tmp_path / "resumed", 6))
    assert a["world_size"] == 2 and len(a["rng"]) == 2
    assert not torch.equal(a["rng"][0]["torch"], a["rng"][1]["torch"])  # per-rank dropout/noise streams
    start = ckpt.load_checkpoint(ckpt.checkpoint_path(tmp_path / "straight", 3))
    assert any(not torch.equal(a["model"][k], start["model"][k]) for k in a["model"])
    for key in a["model"]:
        assert torch.equal(a["model"][key], b["model"][key]), key


def test_env_dist_info(monkeypatch):
    for key in ("RANK", "WORLD_SIZE", "LOCAL_RANK"):
        monkeypatch.delenv(key, raising=False)
    assert env_dist_info() == DistInfo()
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("LOCAL_RANK", "1")
    info = env_dist_info()
    assert info.distributed and not info.is_main and info.local_rank == 1


def test_a_process_group_of_the_caller_is_left_alone(tmp_path, monkeypatch):
    import torch.distributed as dist  # noqa: PLC0415  (torch.distributed: only in DDP runs)

    for key in ("RANK", "WORLD_SIZE", "LOCAL_RANK"):
        monkeypatch.delenv(key, raising=False)
    dist.init_process_group("gloo", init_method=f"file://{tmp_path / 'store'}", rank=0, world_size=1)
    try:
        with distributed_session("cpu") as info:
            assert info == DistInfo()
        assert dist.is_initialized()
    finally:
        dist.destroy_process_group()
