"""atomic_write: whole files or none, and the permissions a plain ``open()`` would give."""

import os
import stat

import pytest

from humos_sim.io import atomic_write, atomic_write_bytes


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_new_file_gets_the_umask_mode_and_an_existing_file_keeps_its_own(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_bytes(b"x")
    atomic_write_bytes(tmp_path / "new.txt", b"y")
    assert _mode(tmp_path / "new.txt") == _mode(plain)
    os.chmod(plain, 0o640)
    atomic_write_bytes(plain, b"z")
    assert plain.read_bytes() == b"z" and _mode(plain) == 0o640


def test_failed_write_leaves_the_old_file_and_no_temp_file(tmp_path):
    path = tmp_path / "result.json"
    atomic_write_bytes(path, b"old")

    def fail(f):
        f.write(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, fail)
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]
