"""Killing ``damperwatch generate`` mid-run and running it again gives the same complete file."""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from damperwatch.cli import main
from damperwatch.datasets import generate, open_dataset
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.exceptions import InputDataError

# Enough records that a run outlasts the first commit (about 1 s of writing) on a quiet
# machine: 2100 records of 400 m take about 2 s since generation runs near 1 ms a record.
ARGS = ["--speeds", "160", "--length", "400", "--realisations", "100", "--seed", "5",
        "--healthy-repeats", "1",
        "--jobs", "1", "--no-progress"]


def _done_count(path) -> int:
    """Records marked done, read without taking the writer's file lock."""
    try:
        with h5py.File(path, "r", locking=False) as f:
            return int(f["done"][()].sum())
    except (OSError, KeyError):
        return 0


def test_sigkill_then_rerun_completes_the_file_identically(tmp_path, capsys):
    out = tmp_path / "killed.h5"
    cmd = [sys.executable, "-m", "damperwatch.cli", "generate", "-o", str(out), *ARGS]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    try:
        while _done_count(out) == 0:  # the first commit (after about a second of writing)
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail("generation ended before it could be interrupted")
            time.sleep(0.02)
        time.sleep(0.3)  # kill while further records are written but not yet committed
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()

    n_total = 21 * 100
    n_done = _done_count(out)
    assert 0 < n_done < n_total
    with pytest.raises(InputDataError, match=f"incomplete: {n_done} of {n_total} records"):
        open_dataset(out)
    with open_dataset(out, allow_incomplete=True) as ds:
        assert ds.killed  # the next run recovers the file before writing on
    assert main(["dataset", "info", str(out)]) == 1
    assert f"INCOMPLETE: {n_done} of {n_total} records written (the generation was killed)" \
        in capsys.readouterr().out

    assert main(["generate", "-o", str(out), *ARGS]) == 0
    assert f"resumed: {n_done} were already done" in capsys.readouterr().out

    spec = DatasetSpec(speeds=(160.0,), length=400.0, realisations=100, seed=5)
    reference = generate(spec, tmp_path / "reference.h5")
    with open_dataset(out) as a, open_dataset(reference) as b:
        assert a.complete and a.spec == spec
        xa, la = a.arrays()
        xb, lb = b.arrays()
    assert np.array_equal(xa, xb, equal_nan=True)
    for name in la:
        assert np.array_equal(la[name], lb[name]), name
    assert main(["dataset", "info", str(out)]) == 0
