"""Output files are written whole or not at all, with the usual permissions."""

import os
import stat

import pytest

from damperwatch.atomic import atomic_output
from damperwatch.exceptions import DamperwatchError


def test_failed_write_leaves_no_file_and_keeps_the_old_one(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_output(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_written_file_follows_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        with atomic_output(tmp_path / "a.txt") as tmp:
            tmp.write_text("x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o644


def test_no_overwrite_without_permission(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("keep")
    with pytest.raises(DamperwatchError, match="--overwrite"), atomic_output(target, False):
        pass
    assert target.read_text() == "keep"
