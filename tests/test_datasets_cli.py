"""Command-line contract of ``generate`` and ``dataset``: exit codes, no overwrite, no traceback."""

import hashlib

import numpy as np
import pytest

from damperwatch.cli import main
from damperwatch.datasets import open_dataset, read_csv
from damperwatch.simulators import TrackSettings

SMALL = ["--dampers", "21", "--levels", "0.4", "0", "--speeds", "140", "160", "--length", "400",
         "--realisations", "1", "--jobs", "1", "--no-progress"]


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "small.h5"
    assert main(["generate", "-o", str(out), *SMALL]) == 0
    return out


def test_generate_writes_a_complete_file_and_prints_a_summary(made, capsys):
    with open_dataset(made) as ds:
        # Five healthy copies per cell by default: as many healthy records as per damper.
        assert len(ds) == 14 and ds.counts() == {"21": 4, "none": 10}
        assert set(ds.labels["speed_kmh"]) == {140.0, 160.0}
    assert main(["generate", "-o", str(made), *SMALL]) == 0  # same settings: nothing to do
    out = capsys.readouterr().out
    assert "14 records (already complete)" in out
    assert "records per failed damper: 21 4, none 10" in out


def test_other_settings_on_an_existing_file_exit_2_and_leave_it_untouched(made, capsys):
    before = _digest(made)
    assert main(["generate", "-o", str(made), *SMALL, "--seed", "9"]) == 2
    err = capsys.readouterr().err
    assert "seed: 0 vs 9" in err and "--overwrite" in err
    assert "Traceback" not in err and err.count("\n") == 1
    assert _digest(made) == before


def test_overwrite_starts_over(tmp_path):
    out = tmp_path / "again.h5"
    assert main(["generate", "-o", str(out), *SMALL]) == 0
    assert main(["generate", "-o", str(out), *SMALL, "--seed", "9", "--overwrite"]) == 0
    with open_dataset(out) as ds:
        assert ds.spec.seed == 9


def test_options_reach_the_spec(tmp_path):
    out = tmp_path / "opts.h5"
    assert main(["generate", "-o", str(out), "--dampers", "11", "--levels", "0", "--pairs",
                 "11+12", "--speeds", "140:160", "--sigma", "1.0:2.0", "--synthesis", "both",
                 "--cross-level", "0.3", "--tolerance", "0.05", "--spring-tolerance", "0.02",
                 "--noise", "0.01", "2%", "--perturb", "0.05", "--length", "400",
                 "--realisations", "1", "--channels", "B11", "B22", "--jobs", "1",
                 "--compression", "none", "--no-progress"]) == 0
    with open_dataset(out) as ds:
        spec, lab = ds.spec, ds.labels
    assert spec.combinations == ("11+12",) and spec.synthesis == ("paper", "gaussian")
    assert spec.sigma.low == pytest.approx(1e-3) and spec.sigma.high == pytest.approx(2e-3)
    assert spec.cross_level == (pytest.approx(3e-4),)
    assert (spec.damper_tolerance, spec.spring_tolerance) == (0.05, 0.02)
    assert (spec.noise_abs, spec.noise_rel) == (0.01, 0.02)
    assert spec.channels == ("B11", "B22") and ds.compression == "none"
    assert np.all((lab["speed_kmh"] >= 140) & (lab["speed_kmh"] <= 160))
    assert set(lab["failed"]) == {"none", "11", "11+12"}
    assert spec.n_components == 300  # the paper's track, repeating every 920 m


def test_track_components_auto_gives_a_track_that_does_not_repeat(tmp_path):
    out = tmp_path / "auto.h5"
    assert main(["generate", "-o", str(out), *SMALL, "--synthesis", "gaussian",
                 "--length", "3000", "--track-components", "auto"]) == 0
    with open_dataset(out) as ds:
        spec = ds.spec
    assert spec.n_components is None
    track = spec.track_settings(1e-3, 0.0, "gaussian")
    assert track.period >= 3000.0 > TrackSettings().period


@pytest.mark.parametrize("bad, message", [
    (["--speeds", "fast"], "'fast' is not a number"),
    (["--speeds", "80:x"], "LO:HI"),
    (["--levels", "1.5"], "levels"),
    (["--dampers", "13"], "13"),
    (["--fs", "20"], "fs >="),
    (["--length", "100"], "too short"),
    (["--sigma", "QN7"], "QN1"),
    (["--noise", "loud"], "--noise value 'loud'"),
    (["--jobs", "0"], "--jobs"),
    (["--tolerance", "0.9"], "tolerance"),
    (["--track-components", "1"], "--track-components"),
])
def test_bad_options_exit_2_with_one_line_and_no_file(tmp_path, capsys, bad, message):
    out = tmp_path / "never.h5"
    assert main(["generate", "-o", str(out), *SMALL, *bad]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not out.exists()


def test_unwritable_or_foreign_output_exits_2(tmp_path, capsys):
    assert main(["generate", "-o", str(tmp_path / "no" / "dir.h5"), *SMALL]) == 2
    notes = tmp_path / "notes.txt"
    notes.write_text("keep me")
    assert main(["generate", "-o", str(notes), *SMALL]) == 2
    assert notes.read_text() == "keep me"
    err = capsys.readouterr().err
    assert "does not exist" in err and "not a dataset this run can resume" in err
    assert "Traceback" not in err


def test_info_export_verify(made, tmp_path, capsys):
    assert main(["dataset", "info", str(made)]) == 0
    out = capsys.readouterr().out
    assert "complete" in out and "records per failed: 21: 4, none: 10" in out
    csv = tmp_path / "rec.csv"
    assert main(["dataset", "export", str(made), "--index", "3", "-o", str(csv)]) == 0
    rec = read_csv(csv, min_duration=5.0)
    with open_dataset(made) as ds:
        assert np.array_equal(rec.accelerations.astype(np.float32),
                              ds.record(3).accelerations.astype(np.float32))
    before = _digest(csv)
    assert main(["dataset", "export", str(made), "--index", "3", "-o", str(csv)]) == 2
    other = tmp_path / "x.csv"
    assert main(["dataset", "export", str(made), "--index", "60", "-o", str(other)]) == 2
    assert _digest(csv) == before and not (tmp_path / "x.csv").exists()
    assert main(["dataset", "verify", str(made), "--records", "3"]) == 0
    assert main(["dataset", "info", str(tmp_path / "missing.h5")]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "integers in [0, 14)" in err and "does not exist" in err
    assert "Traceback" not in err


def test_verify_detects_a_damaged_record(made, tmp_path, capsys):
    import shutil

    import h5py

    copy = tmp_path / "damaged.h5"
    shutil.copy(made, copy)
    with h5py.File(copy, "r+") as f:
        f["chunk_crc32"][4] ^= 1
    assert main(["dataset", "verify", str(copy)]) == 2
    assert "record(s) [4] do not match their checksums" in capsys.readouterr().err
