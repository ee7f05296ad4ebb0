"""Atomic checkpoints of a training run (the weights-only model file: humos_sim.model.weights).

A run directory holds ``ckpt-<step>.pt`` (full training state: model, optimizer, scheduler,
step, RNG states of torch/CUDA/numpy/python, data order, config) and ``model.pt`` (config +
weights only: what ``retarget``/``sample``/``demo`` load; small enough to ship). Every file is
written to a temporary file in the same directory, flushed to disk and moved into place
with ``os.replace``, so a crash (even ``kill -9``) leaves either the old file or the new one,
never a torn one.
"""

from __future__ import annotations

import random
import re
from pathlib import Path

import numpy as np
import torch

from humos_sim.io import atomic_write
from humos_sim.model.weights import CHECKPOINT_FORMAT

CHECKPOINT_RE = re.compile(r"^ckpt-(\d{8})\.pt$")


def checkpoint_path(run_dir: Path | str, step: int) -> Path:
    return Path(run_dir) / f"ckpt-{step:08d}.pt"


def atomic_save(obj, path: Path | str) -> None:
    """``torch.save`` through :func:`humos_sim.io.atomic_write` (temp file, fsync, rename)."""
    atomic_write(path, lambda f: torch.save(obj, f))


def list_checkpoints(run_dir: Path | str) -> list[tuple[int, Path]]:
    """(step, path) of the complete checkpoints in ``run_dir``, oldest first."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in run_dir.iterdir() if (m := CHECKPOINT_RE.match(p.name))]
    return sorted(found)


def latest_checkpoint(run_dir: Path | str) -> Path | None:
    found = list_checkpoints(run_dir)
    return found[-1][1] if found else None


def prune_checkpoints(run_dir: Path | str, keep: int) -> None:
    """Remove all but the newest ``keep`` checkpoints."""
    for _, path in list_checkpoints(run_dir)[:-keep]:
        path.unlink(missing_ok=True)


def remove_stale_temporaries(run_dir: Path | str) -> None:
    """Delete temporary files a killed writer left behind (call before writing again)."""
    run_dir = Path(run_dir)
    if run_dir.is_dir():
        for path in run_dir.glob(".*.tmp"):
            path.unlink(missing_ok=True)


def capture_rng_state() -> dict:
    """RNG states of python, numpy, torch (CPU) and every CUDA device."""
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        cuda = state["cuda"]
        if len(cuda) == torch.cuda.device_count():
            torch.cuda.set_rng_state_all(cuda)
        else:
            torch.cuda.set_rng_state(cuda[0])


def load_checkpoint(path: Path | str, map_location="cpu") -> dict:
    """A training checkpoint (``weights_only=False``: it holds RNG states and numpy arrays —
    load only checkpoints you wrote or trust)."""
    data = torch.load(path, map_location=map_location, weights_only=False)
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a humos-sim training checkpoint")
    return data
