"""The verdict: calibrated thresholds, reasons that name the figure and its limit, and the shipped
calibration passing clean mocap and failing gross corruptions for the expected reason."""

import json
import math

import numpy as np
import pytest

from eval.corruptions import parse_corruption
from eval.verdict import (
    CRITERIA,
    CRITERION,
    calibrate,
    calibrated_thresholds,
    clean_motions,
    judge,
    kinematic_figures,
    load_calibration,
    save_calibration,
    threshold,
)
from humos_sim.errors import InputError


def test_threshold_is_the_widened_quantile_and_never_below_the_floor():
    values = np.linspace(0.0, 10.0, 101)
    assert threshold(CRITERION["zmp_outside_pct"], values, 0.99, 0.1) == pytest.approx(9.9 * 1.1)
    assert threshold(CRITERION["penetrate_cm"], np.zeros(50)) == CRITERION["penetrate_cm"].floor
    low = threshold(CRITERION["sim_fall_fraction"], values / 10.0, 0.99, 0.1)  # a "min" criterion
    assert low == pytest.approx(0.01 * 0.9)
    with pytest.raises(ValueError, match="no finite clean value"):
        threshold(CRITERION["root_jump_cm"], [float("nan")])


def test_judge_reads_each_figure_against_its_threshold():
    verdict = judge({"ground_gap_cm": 4.1, "penetrate_cm": 0.0, "foot_slide_cm_s": float("nan"),
                     "sim_fall_fraction": 0.2},
                    {"ground_gap_cm": 1.2, "penetrate_cm": 0.5, "foot_slide_cm_s": 5.0, "sim_fall_fraction": 0.5})
    assert not verdict.plausible
    by = {c.criterion.figure: c for c in verdict.checks}
    assert by["ground_gap_cm"].passed is False and by["penetrate_cm"].passed is True
    assert by["foot_slide_cm_s"].passed is None  # undefined: not judged, not a failure
    assert by["sim_fall_fraction"].passed is False
    assert by["ground_gap_cm"].reason == "feet float above the floor by 4.1 cm, limit 1.2"
    assert by["sim_fall_fraction"].reason == "the PD-tracked humanoid stays up for 20.0%, at least 50.0"
    assert [c.criterion.figure for c in verdict.failures] == ["ground_gap_cm", "sim_fall_fraction"]
    d = verdict.to_dict()
    assert d["plausible"] is False and len(d["reasons"]) == 2 and d["criteria"][2]["value"] is None
    json.dumps(d)


def test_reported_criteria_are_shown_but_do_not_decide():
    verdict = judge({"zmp_outside_pct": 200.0, "penetrate_cm": 0.0}, {"zmp_outside_pct": 125.0, "penetrate_cm": 0.5})
    zmp = next(c for c in verdict.checks if c.criterion.figure == "zmp_outside_pct")
    assert zmp.passed is False and not zmp.criterion.judged
    assert verdict.plausible and verdict.failures == ()
    assert verdict.to_dict()["criteria"][1]["judged"] is False


def test_calibration_round_trip_and_bad_files(tmp_path):
    rows = [{"penetrate_cm": 0.0, "ground_gap_cm": 0.1 * i, "root_jump_cm": float("nan")} for i in range(20)]
    cal = calibrate(rows, "synthetic")
    assert set(cal["thresholds"]) == {"penetrate_cm", "ground_gap_cm"}  # no finite root_jump value
    path = save_calibration(cal, tmp_path / "cal.json")
    assert load_calibration(path) == cal
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(InputError, match="not valid JSON"):
        load_calibration(tmp_path / "bad.json")
    (tmp_path / "old.json").write_text(json.dumps({"version": 0}))
    with pytest.raises(InputError, match="expected version"):
        load_calibration(tmp_path / "old.json")
    with pytest.raises(InputError, match="does not exist"):
        load_calibration(tmp_path / "missing.json")


def test_shipped_calibration_covers_every_kinematic_criterion():
    cal = load_calibration()
    assert {c.figure for c in CRITERIA if c.source == "kinematic"} <= set(cal["thresholds"])
    assert cal["date"] and "deepmimic" in cal["data"].lower()
    assert all(math.isfinite(t["threshold"]) for t in cal["thresholds"].values())


@pytest.fixture(scope="module")
def planted_walk():
    (_, _, motion, body), = clean_motions(("walk",), ("source",))
    return motion, body


def test_clean_walk_passes_and_gross_corruptions_fail_for_their_reason(planted_walk):
    motion, body = planted_walk
    thresholds = calibrated_thresholds(load_calibration())
    assert judge(kinematic_figures(motion, body), thresholds).plausible
    for spec, figure in (("float:0.2", "ground_gap_cm"), ("sink:0.1", "penetrate_cm"),
                         ("teleport:1", "root_jump_cm"), ("skate:1", "foot_slide_cm_s")):
        verdict = judge(kinematic_figures(parse_corruption(spec).apply(motion), body), thresholds)
        assert not verdict.plausible, spec
        assert figure in {c.criterion.figure for c in verdict.failures}, spec
