import random

import numpy as np
import pytest
import torch

from humos_sim.model import weights
from humos_sim.train import checkpoint as ckpt


def test_atomic_save_replaces_and_leaves_no_temporaries(tmp_path):
    path = tmp_path / "run" / "x.pt"
    ckpt.atomic_save({"a": 1}, path)
    ckpt.atomic_save({"a": 2}, path)
    assert torch.load(path)["a"] == 2
    assert [p.name for p in path.parent.iterdir()] == ["x.pt"]


def test_a_failed_save_keeps_the_old_file(tmp_path):
    path = tmp_path / "x.pt"
    ckpt.atomic_save({"a": 1}, path)

    class Unpicklable:
        def __reduce__(self):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        ckpt.atomic_save({"a": Unpicklable()}, path)
    assert torch.load(path)["a"] == 1 and len(list(tmp_path.iterdir())) == 1


def test_list_prune_and_stale_temporaries(tmp_path):
    for step in (5, 10, 15, 20):
        ckpt.atomic_save({"step": step}, ckpt.checkpoint_path(tmp_path, step))
    (tmp_path / ".ckpt-00000025.pt.abc.tmp").write_bytes(b"torn")
    assert [s for s, _ in ckpt.list_checkpoints(tmp_path)] == [5, 10, 15, 20]
    ckpt.prune_checkpoints(tmp_path, 2)
    assert [s for s, _ in ckpt.list_checkpoints(tmp_path)] == [15, 20]
    assert ckpt.latest_checkpoint(tmp_path).name == "ckpt-00000020.pt"
    ckpt.remove_stale_temporaries(tmp_path)
    assert not list(tmp_path.glob(".*.tmp"))
    assert ckpt.latest_checkpoint(tmp_path / "missing") is None


def test_rng_state_round_trip():
    state = ckpt.capture_rng_state()
    expected = (random.random(), np.random.rand(), torch.rand(1))
    random.random(), np.random.rand(), torch.rand(1)
    ckpt.restore_rng_state(state)
    got = (random.random(), np.random.rand(), torch.rand(1))
    assert got[0] == expected[0] and got[1] == expected[1] and torch.equal(got[2], expected[2])


def test_model_file_loads_weights_only(tmp_path):
    payload = weights.model_payload({"name": "x"}, {"w": torch.ones(2)}, 3)
    ckpt.atomic_save(payload, tmp_path / "model.pt")
    data = weights.read_model_file(tmp_path / "model.pt")
    assert data["step"] == 3 and torch.equal(data["model"]["w"], torch.ones(2))
    with pytest.raises(ValueError, match="not a humos-sim"):
        ckpt.load_checkpoint(tmp_path / "model.pt")
