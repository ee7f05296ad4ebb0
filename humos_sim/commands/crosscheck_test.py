"""``humos-sim crosscheck``: statistics as JSON, the files under --out, and bad input."""

import json

from humos_sim import cli


def test_crosscheck_json_and_files(tmp_path, capsys, adult_male_body):
    out = tmp_path / "cc"
    assert cli.main(["crosscheck", "deepmimic:walk", "--identity", "adult-male", "--feedforward",
                     "--out", str(out), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert json.loads((out / "crosscheck.json").read_text()) == stats
    assert stats["zmp_vs_inverse_dynamics_mm"]["median"] < 0.1  # 250 Hz: 0.007 mm measured
    e_c = stats["sim_zmp_vs_sim_cop_mm"]
    assert e_c["frames"] > 200 and e_c["median"] < 2.0, e_c  # feed-forward: 261 frames, 0.9 mm
    assert stats["zmp_vs_sim_cop_mm"]["frames"] > 60  # feed-forward keeps it on the reference longer
    names = {p.name for p in out.iterdir()}
    assert {"crosscheck.npz", "zmp_cop_timeseries.png", "zmp_cop_topdown.png", "zmp_cop_simulated.png"} <= names


def test_crosscheck_says_why_e_is_undefined_and_rejects_bad_fps(tmp_path, capsys, adult_male_body):
    assert cli.main(["crosscheck", "deepmimic:walk", "--identity", "adult-male", "--fps", "240"]) == 0
    captured = capsys.readouterr()
    assert "E is undefined at 240 fps" in captured.err and "sim_zmp_vs_sim_cop_mm" in captured.out
    assert cli.main(["crosscheck", "deepmimic:walk", "--identity", "adult-male", "--fps", "-1"]) == 2
    assert "--fps" in capsys.readouterr().err
