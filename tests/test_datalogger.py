"""Data-logger files: --columns, --units g, --remove-mean, --time-column, '#' metadata lines,
several files at once (--jobs) and long records by windows (--window)."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from damperwatch.cli import main
from damperwatch.datasets import csvstream
from damperwatch.datasets.csvio import GRAVITY, parse_metadata, read_csv, write_csv
from damperwatch.exceptions import InputDataError
from damperwatch.records import Record
from damperwatch.simulators import DamperState, TrackSettings, simulate

SPEED = 120.0


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    """A failed-21 record without its lead-in, as clean CSV and as a data logger writes it."""
    folder = tmp_path_factory.mktemp("logger")
    rec = simulate(SPEED, DamperState({"21": 0.0}), track=TrackSettings(length=1500.0),
                   seed=2)
    start = int(np.ceil(rec.analysis_start * rec.fs))
    clean = rec.window(start, rec.n_samples).select(["B11", "B12", "B21", "B22"])
    clean = Record(clean.accelerations - clean.accelerations.mean(axis=1, keepdims=True),
                   clean.fs, clean.channels, SPEED, 0.0, {"vehicle_id": "4711"})
    write_csv(clean, folder / "clean.csv")
    # the logger: its own names, time in a column 't', g with gravity, a temperature column
    t = clean.time
    g = clean.accelerations / GRAVITY + 1.0
    lines = ["# vehicle_id: 4711", "# start_time: 2026-12-16T05:00:00Z", "# logger: XYZ-8",
             "t,acc_fl,acc_fr,acc_rl,acc_rr,temp"]
    lines += [f"{t[i]:.6f},{g[0, i]:.9g},{g[1, i]:.9g},{g[2, i]:.9g},{g[3, i]:.9g},21.5"
              for i in range(t.size)]
    (folder / "logger.csv").write_text("\n".join(lines) + "\n")
    return {"clean": str(folder / "clean.csv"), "logger": str(folder / "logger.csv"),
            "record": clean, "folder": folder}


def _json(text):
    return [json.loads(line) for line in text.splitlines() if line.strip()]


LOGGER = ["--columns", "acc_fl=B11,acc_fr=B12,acc_rl=B21,acc_rr=B22,temp=none",
          "--time-column", "t", "--units", "g", "--remove-mean"]


def test_a_logger_file_scores_as_the_clean_one(measured, capsys):
    assert main(["score", measured["clean"], "--json"]) == 0
    (clean,) = _json(capsys.readouterr().out)
    assert main(["score", measured["logger"], "--speed", str(SPEED), "--json", *LOGGER]) == 0
    (logger,) = _json(capsys.readouterr().out)
    assert clean["damper"] == logger["damper"] == "21"
    assert logger["speed_source"] == "argument" and clean["speed_source"] == "header"
    # the same accelerations to the 9 digits written: the same scores
    assert logger["scores"] == pytest.approx(clean["scores"], abs=1e-6)


def test_metadata_lines_are_read_back(measured):
    rec = read_csv(measured["logger"], speed_kmh=SPEED, time_column="t", units="g",
                   remove_mean=True, columns={"acc_fl": "B11", "acc_fr": "B12",
                                              "acc_rl": "B21", "acc_rr": "B22", "temp": None})
    assert rec.metadata["vehicle_id"] == "4711"
    assert rec.metadata["start_time"] == "2026-12-16T05:00:00Z"
    assert rec.metadata["header"]["logger"] == "XYZ-8"
    np.testing.assert_allclose(rec.accelerations, measured["record"].accelerations, atol=1e-7)
    clean = read_csv(measured["clean"])
    assert clean.speed_kmh == SPEED and clean.metadata["vehicle_id"] == "4711"


def test_exported_dataset_record_carries_speed_lead_in_and_label(tmp_path):
    from damperwatch.datasets import DatasetSpec, export_csv, generate

    spec = DatasetSpec(levels=(0.2,), corners=("12",), healthy=False, speeds=(100.0,),
                       length=600.0, seed=3)
    generate(spec, tmp_path / "d.h5", n_jobs=1, progress=False)
    rec = export_csv(tmp_path / "d.h5", 0, tmp_path / "r.csv")
    back = read_csv(tmp_path / "r.csv")
    assert back.speed_kmh == pytest.approx(100.0) and back.metadata["speed_source"] == "header"
    assert back.analysis_start == pytest.approx(rec.analysis_start, rel=1e-8)
    assert back.metadata["header"]["failed"] == "12"
    np.testing.assert_allclose(back.accelerations, rec.accelerations, rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("lines, words", [
    (["# speed_kmh: fast"], ["line 1", "speed_kmh", "> 0"]),
    (["# speed_kmh: -3"], ["line 1"]),
    (["# analysis_start_s: -1"], [">= 0"]),
    (["# vehicle_id: a", "# vehicle_id: b"], ["line 2", "second time"]),
])
def test_bad_metadata_lines_are_named(lines, words):
    with pytest.raises(InputDataError) as info:
        parse_metadata(list(enumerate(lines, start=1)), "CSV file 'x.csv'")
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("argv, words", [
    (["--columns", "acc_fl"], ["NAME=TARGET"]),
    (["--columns", "acc_fl=B33"], ["B33", "none"]),
    (["--time-column", "clock"], ["clock"]),
    (["--skip", "-2"], ["--skip"]),
])
def test_bad_logger_options_are_one_line(measured, capsys, argv, words):
    code = main(["score", measured["logger"], "--speed", "120", *argv])
    err = capsys.readouterr().err
    # one line (a file that cannot be read: its line, then the count of failed files)
    assert code == 2 and err.count("\n") <= 2 and "Traceback" not in err
    for word in words:
        assert word in err.splitlines()[0]


def test_unknown_column_hint_names_an_existing_option(measured, capsys):
    """The hint's --columns NAME=B11 is accepted as written."""
    code = main(["score", measured["logger"], "--speed", "120"])
    err = capsys.readouterr().err
    assert code == 2 and "--columns t=B11" in err
    # following the hints (map the names, then the time column, g and the mean) scores it
    assert main(["score", measured["logger"], "--speed", "120", *LOGGER]) == 0


def test_jobs_keep_the_order(measured, capsys):
    files = [measured["clean"], measured["logger"], measured["clean"]]
    assert main(["score", *files, "--speed", "120", "--json", "--jobs", "1", *LOGGER[:0]]) == 2
    serial = capsys.readouterr().out
    assert main(["score", *files, "--speed", "120", "--json", "--jobs", "2"]) == 2
    parallel = capsys.readouterr().out
    assert serial == parallel
    assert [d["file"] for d in _json(parallel)] == files


def test_windows_tile_the_record_and_match_read_csv(measured, monkeypatch):
    """Read in blocks of 1000 rows, the windows are read_csv's record cut by distance."""
    monkeypatch.setattr(csvstream, "BLOCK_ROWS", 1000)
    whole = read_csv(measured["clean"])
    wins = list(csvstream.iter_windows(measured["clean"], 300.0))
    v = SPEED / 3.6
    assert [w.index for w in wins] == list(range(len(wins)))
    assert wins[0].start_s == 0 and wins[-1].end_s == pytest.approx(whole.duration)
    for a, b in itertools.pairwise(wins):
        assert a.end_s == pytest.approx(b.start_s) and a.end_m == pytest.approx(b.start_m)
    for w in wins[:-1]:
        assert 300.0 <= w.end_m - w.start_m <= 300.0 + 1.01 * v / whole.fs  # whole samples
        assert w.start_m == pytest.approx(w.start_s * v)
    # the last window holds the rest (at least half a window)
    assert 150.0 <= wins[-1].end_m - wins[-1].start_m < 450.0
    joined = np.hstack([w.record.accelerations for w in wins])
    np.testing.assert_array_equal(joined, whole.accelerations)


def test_each_window_gets_the_seconds_before_it_as_lead_in(measured):
    """A window's filters start on the previous window's last seconds (left out of its
    statistics), so the Kalman bank's start-up run-in costs no window its own data."""
    from damperwatch.commands.score_windows import _with_run_in

    wins = list(csvstream.iter_windows(measured["clean"], 300.0))
    out = list(_with_run_in(iter(wins), 2.0))
    assert [w.index for w, _ in out] == [w.index for w in wins]
    first = out[0][1]
    assert first is wins[0].record  # nothing before the first window
    for (prev, _), (win, rec) in itertools.pairwise(out):
        k = round(2.0 * rec.fs)
        assert rec.analysis_start == pytest.approx(k / rec.fs)
        np.testing.assert_array_equal(rec.accelerations[:, :k],
                                      prev.record.accelerations[:, -k:])
        np.testing.assert_array_equal(rec.analysed(), win.record.accelerations)


def test_score_window_lines_and_whole_file(measured, capsys):
    assert main(["score", measured["clean"], "--window", "400", "--json", "--detector", "rms"]) == 0
    lines = _json(capsys.readouterr().out)
    *windows, whole = lines
    assert whole["window"] == "all" and whole["n_windows"] == len(windows) >= 2
    assert whole["damper"] == "21"
    assert {"start_s", "end_s", "start_m", "end_m"} <= set(windows[0])
    assert whole["end_m"] == pytest.approx(windows[-1]["end_m"])
    # the pooled scores: the sample-weighted geometric mean of the windows' scores
    from damperwatch.commands.score_windows import pool_windows
    from damperwatch.detectors.base import LABELS

    s = np.array([[w["scores"][k] for k in LABELS] for w in windows])
    n = np.array([w["end_s"] - w["start_s"] for w in windows])
    _, pooled = pool_windows(s, n, 0.5)
    assert list(whole["scores"].values()) == pytest.approx(pooled.tolist(), abs=1e-3)
