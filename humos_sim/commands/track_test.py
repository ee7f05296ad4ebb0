"""``humos-sim track``: JSON summary, files, bad input."""

import json

from humos_sim import cli
from tracking.result import TrackResult

KEYS = {"motion", "identity", "success", "failure_reason", "time_to_fall_s", "mpjpe_mm",
        "residual_force_mean_n", "residual_force_pct_bw"}


def test_track_json_and_files(tmp_path, capsys, adult_male_body):
    out = tmp_path / "track"
    code = cli.main(["track", "deepmimic:run", "deepmimic:walk", "--identity", "adult-male", "--assist",
                     "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert [i["motion"] for i in summary["items"]] == ["deepmimic:run", "deepmimic:walk"]
    assert all(set(i) == KEYS for i in summary["items"])
    assert summary["items"][1]["success"] and summary["items"][1]["identity"] == "adult-male"
    assert json.loads((out / "track.json").read_text()) == summary
    result = TrackResult.load(out / "01_deepmimic_walk.npz")
    assert result.metrics.success and result.config["assist"] is True
    assert result.config["assist_vertical_timeconst"] is None
    assert (out / "01_deepmimic_walk.json").is_file()


def test_track_bad_input(tmp_path, capsys):
    assert cli.main(["track", "deepmimic:nope", "--identity", "adult-male", "--out", str(tmp_path)]) == 2
    assert "unknown DeepMimic clip" in capsys.readouterr().err
    assert cli.main(["track", "deepmimic:walk", "--identity", "adult-male", "--out", str(tmp_path),
                     "--cycles", "0"]) == 2
    assert "--cycles" in capsys.readouterr().err
    assert cli.main(["track", "deepmimic:walk", "--identity", "adult-male", "--out", str(tmp_path), "--assist",
                     "--assist-vertical-timeconst", "-0.2"]) == 2
    assert "assist_vertical_timeconst" in capsys.readouterr().err
