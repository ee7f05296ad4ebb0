"""The CLI's stdout under ``--json`` is the JSON alone, whatever libraries print meanwhile."""

import json
import os
import subprocess
import sys

import pytest

from humos_sim.cli import COMMANDS, main
from humos_sim.commands._common import json_stdout, print_json


def test_json_stdout_sends_other_prints_to_stderr(capsys):
    with json_stdout():
        print("Warp 1.20.1 initialized:")
        print_json({"ok": True})
    out, err = capsys.readouterr()
    assert json.loads(out) == {"ok": True} and err == "Warp 1.20.1 initialized:\n"


def test_body_json_on_a_fresh_body_cache_is_valid_json(tmp_path, adult_male_body):
    """A body built from scratch in a new process initialises warp, whose banner goes to stdout."""
    env = os.environ | {"HUMOS_SIM_CACHE_DIR": str(tmp_path)}
    run = subprocess.run([sys.executable, "-m", "humos_sim.cli", "body", "--identity", "adult-male", "--json"],
                         env=env, capture_output=True, text=True, check=True)
    assert "Warp" in run.stderr  # the banner was printed, to stderr
    summary = json.loads(run.stdout)
    assert abs(summary["mass_kg"] - adult_male_body.total_mass) < 1e-6


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_subcommand_has_help(command, capsys):
    """Flags made from configuration fields render (their docstrings become help text)."""
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert f"usage: humos-sim {command}" in capsys.readouterr().out
