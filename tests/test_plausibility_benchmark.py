"""The plausibility benchmark's options: projected specs and clips are checked before any work."""

import pytest

from benchmarks.plausibility import main, moderate_specs, parse_specs, projection_settings
from humos_sim.errors import InputError


def test_projected_specs_parse_and_default_to_clean_and_the_moderate_severities():
    assert parse_specs("clean, skate:0.30,speed:2") == ("clean", "skate:0.3", "speed:2")
    assert moderate_specs()[:3] == ("clean", "float:0.05", "sink:0.05")
    with pytest.raises(InputError, match="expected a comma-separated list"):
        parse_specs(" , ")
    with pytest.raises(InputError, match="expected NAME:VALUE"):
        parse_specs("clean,skating:0.3")


@pytest.mark.parametrize("argv, message", [
    (["--clips", "walk", "--proj-clips", "run"], "--proj-clips: expected clips of --clips, got run"),
    (["--clips", "walk", "--proj-clips", "walk", "--proj-max-seconds", "0"], "--proj-max-seconds: expected a positive"),
    (["--clips", "walk", "--proj-clips", "walk", "--proj-samples", "0"], "--proj-samples: expected a positive"),
    (["--clips", "walk", "--identities", "source", "--proj-identities", "tall-male"], "--proj-identities: expected"),
])
def test_bad_projection_options_are_clear_errors(tmp_path, argv, message):
    with pytest.raises(InputError, match=message):
        main(["--out", str(tmp_path), *argv])


def test_projection_settings_are_one_per_calibration():
    a, b = {"samples": 32, "max_seconds": 1.0, "backend": "mujoco"}, {"samples": 64, "max_seconds": 2.0,
                                                                        "backend": "warp"}
    assert projection_settings([{"x": 1}]) is None
    rows = [{"clip": "walk", "identity": "source", "proj_settings": a},
            {"clip": "punch", "identity": "source", "proj_settings": dict(a)}, {"x": 1}]
    assert projection_settings(rows) == {**a, "clips": ["punch", "walk"], "identities": ["source"]}
    with pytest.raises(InputError, match="projected rows made with different settings"):
        projection_settings([{"proj_settings": a}, {"proj_settings": b}])
