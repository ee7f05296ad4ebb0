"""TrackResult files: round trip, JSON summary, CLI item keys, atomic writes."""

import dataclasses
import json
from typing import Any

import numpy as np
import pytest

from humos_sim.errors import InputError
from tracking.result import FRAME_ARRAYS, ClipMetrics, TrackResult

CLI_KEYS = ["motion", "identity", "success", "failure_reason", "time_to_fall_s", "mpjpe_mm",
            "residual_force_mean_n", "residual_force_pct_bw"]


def _result(success: bool = True) -> TrackResult:
    fields: dict[str, Any] = {f.name: 1.5 for f in dataclasses.fields(ClipMetrics)}
    fields.update(success=success, failure_reason="" if success else "fell", frames_evaluated=3,
                  time_to_fall_s=None if success else 0.25, mpjpe_mm=float("nan") if not success else 12.0)
    rng = np.random.default_rng(0)
    arrays = {k: rng.normal(size=(3, 4)) for k in FRAME_ARRAYS}
    return TrackResult(motion="deepmimic:walk", identity={"backend": "anny", "name": "adult-male"},
                       identity_label="adult-male", config={"assist": True}, metrics=ClipMetrics(**fields),
                       arrays=arrays)


@pytest.mark.parametrize("success", [True, False])
def test_round_trip(tmp_path, success):
    result = _result(success)
    npz, js = result.save(tmp_path / "out" / "00_walk")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["00_walk.json", "00_walk.npz"]  # no temp files
    back = TrackResult.load(npz)
    assert back.motion == result.motion and back.config == result.config
    for key in FRAME_ARRAYS:
        assert np.array_equal(back.arrays[key], result.arrays[key])
    summary = json.loads(js.read_text())
    assert summary["success"] is success and summary["format"] == "humos-sim-track"
    if success:
        assert back.metrics == result.metrics and summary["time_to_fall_s"] is None
    else:
        assert summary["mpjpe_mm"] is None and np.isnan(back.metrics.mpjpe_mm)  # NaN -> JSON null -> NaN


def test_item_dict_keys():
    item = _result().item_dict()
    assert list(item) == CLI_KEYS
    json.dumps(item, allow_nan=False)


def test_load_rejects_other_files(tmp_path):
    path = tmp_path / "x.npz"
    np.savez(path, a=np.zeros(2))
    with pytest.raises(InputError, match="meta"):
        TrackResult.load(path)
    with pytest.raises(InputError):
        TrackResult.load(tmp_path / "missing.npz")
