"""``humos-sim evaluate`` on files given by a pattern: generated joint positions, evaluated on
a body, one row per file."""

import csv

import numpy as np
import pytest

from humos_sim import cli
from humos_sim.commands.evaluate import expand_motions
from humos_sim.data import load_motion
from humos_sim.errors import InputError
from humos_sim.skeleton import TPOSE_JOINTS


def test_a_pattern_evaluates_every_matching_file(tmp_path, capsys, adult_male_body):
    for clip in ("walk", "run"):
        np.save(tmp_path / f"{clip}.npy", load_motion(f"deepmimic:{clip}").joint_positions(np.array(TPOSE_JOINTS)))
    assert expand_motions((str(tmp_path / "*.npy"), "deepmimic:kick")) == (
        str(tmp_path / "run.npy"), str(tmp_path / "walk.npy"), "deepmimic:kick")
    out = tmp_path / "eval"
    assert cli.main(["evaluate", "--motions", str(tmp_path / "*.npy"), "--identities", "adult-male",
                     "--methods", "source", "--max-seconds", "0.8", "--no-sim", "--no-report",
                     "--out", str(out)]) == 0
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["motion"] for r in rows) == [str(tmp_path / "run.npy"), str(tmp_path / "walk.npy")]
    assert all(r["status"] == "ok" and float(r["float_cm"]) >= 0.0 for r in rows)
    with pytest.raises(InputError, match="matches no file"):
        expand_motions((str(tmp_path / "*.bvh"),))
