"""``damperwatch score``: the command-line contract (JSON keys, exit codes, bad files)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from damperwatch.cli import main
from damperwatch.datasets.csvio import GRAVITY, write_csv
from damperwatch.datasets.generate import record_for
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.detectors.persistence import save_detector
from damperwatch.detectors.registry import make_detector
from damperwatch.records import Record
from damperwatch.simulators import DamperState, TrackSettings, simulate

# Small training sets: fewer healthy records than a 1 % rate needs (the warning is
# tested in test_detectors_classifiers.py).
pytestmark = pytest.mark.filterwarnings("ignore:the decision threshold is set on")

KEYS = {"file", "damper", "remaining_fraction", "fault_score", "scores", "detector",
        "speed_kmh", "speed_source"}
#: Added when the record's front-rear delay gives its speed (front and rear points).
ESTIMATE_KEYS = {"speed_estimate_kmh", "speed_uncertainty_kmh"}
SPEED = 120.0


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A healthy and a failed-21 record as CSV, without the lead-in (as measured)."""
    folder = tmp_path_factory.mktemp("score")
    track = TrackSettings(length=1200.0, synthesis="gaussian", cross_level_sigma=0.3e-3)
    out = {}
    for name, damper in (("healthy", DamperState()), ("failed21", DamperState({"21": 0.0}))):
        rec = simulate(SPEED, damper, track=track, seed=8)
        start = int(np.ceil(rec.analysis_start * rec.fs))
        clean = Record(rec.accelerations[:, start:], rec.fs, rec.channels, SPEED)
        write_csv(clean, folder / f"{name}.csv")
        out[name] = str(folder / f"{name}.csv")
        if name == "healthy":  # as a logger writes it: no speed anywhere in the file
            write_csv(Record(clean.accelerations, clean.fs, clean.channels), folder / "bare.csv")
            out["bare"] = str(folder / "bare.csv")
    # A front damper gone: the four-equal-corners delay filters read it ~10 % off.
    rec = simulate(SPEED, DamperState({"11": 0.0}), track=track, seed=9)
    start = int(np.ceil(rec.analysis_start * rec.fs))
    for name, speed in (("failed11", SPEED), ("failed11-bare", None)):
        write_csv(Record(rec.accelerations[:, start:], rec.fs, rec.channels, speed),
                  folder / f"{name}.csv")
        out[name] = str(folder / f"{name}.csv")
    (folder / "semicolon.csv").write_text("time_s;B11\n0;0.1\n0.002;0.2\n")
    out["bad"] = str(folder / "semicolon.csv")
    out["missing"] = str(folder / "does-not-exist.csv")
    front = Record(clean.accelerations[1:3], clean.fs, ("B11", "B12"), SPEED)
    write_csv(front, folder / "front-only.csv")
    out["front"] = str(folder / "front-only.csv")
    in_g = Record(clean.accelerations / GRAVITY, clean.fs, clean.channels, SPEED)
    write_csv(in_g, folder / "failed21-g.csv")
    out["g"] = str(folder / "failed21-g.csv")
    return out


def _json_lines(text):
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def test_default_kalman_needs_no_model_and_prints_json(files, capsys):
    code = main(["score", files["healthy"], files["failed21"], "--speed", str(SPEED),
                 "--json"])
    captured = capsys.readouterr()
    assert code == 0 and captured.err == ""
    lines = _json_lines(captured.out)
    assert [d["file"] for d in lines] == [files["healthy"], files["failed21"]]
    for d in lines:
        # A failed damper's verdict: the speed is checked with that bogie's filters.
        filters = {"speed_filters"} if d["damper"] != "none" else set()
        assert set(d) == KEYS | ESTIMATE_KEYS | filters and d["detector"] == "kalman"
        assert d["speed_kmh"] == SPEED  # the given speed is used, the estimate reported
        assert set(d["scores"]) == {"none", "11", "12", "21", "22"}
        assert sum(d["scores"].values()) == pytest.approx(1.0)
        assert d["fault_score"] == pytest.approx(1 - d["scores"]["none"])
    assert lines[0]["damper"] == "none" and lines[0]["remaining_fraction"] == 1.0
    assert lines[1]["damper"] == "21" and lines[1]["remaining_fraction"] < 0.3


def test_text_output_names_the_damper(files, capsys):
    assert main(["score", files["failed21"], "--speed", str(SPEED)]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and "damper 21 failed" in out and "[kalman]" in out


def test_one_bad_file_does_not_stop_the_others(files, capsys):
    order = [files["bad"], files["healthy"], files["missing"], files["failed21"]]
    code = main(["score", *order, "--speed", str(SPEED), "--json"])
    captured = capsys.readouterr()
    assert code == 2
    lines = _json_lines(captured.out)
    assert [d["file"] for d in lines] == order
    assert set(lines[0]) == {"file", "error"} and "semicolon" in lines[0]["error"]
    assert set(lines[2]) == {"file", "error"} and "does not exist" in lines[2]["error"]
    assert lines[1]["damper"] == "none" and lines[3]["damper"] == "21"
    err = captured.err.splitlines()
    assert len(err) == 3 and "2 of 4" in err[-1]
    assert "Traceback" not in captured.err


def test_two_workers_print_what_one_prints(files, capsys):
    order = [files["bad"], files["healthy"], files["missing"], files["failed21"]]
    outputs = []
    for jobs in ("1", "2"):
        code = main(["score", *order, "--speed", str(SPEED), "--json", "--jobs", jobs])
        outputs.append((code, capsys.readouterr()))
    (code1, one), (code2, two) = outputs
    assert code1 == code2 == 2
    assert two.out == one.out and two.err == one.err
    assert [d["file"] for d in _json_lines(two.out)] == order


def test_missing_point_is_named(files, capsys):
    code = main(["score", files["front"], "--speed", str(SPEED), "--points", "B21,B22"])
    err = capsys.readouterr().err
    assert code == 2 and "B21" in err and "Traceback" not in err


def test_chosen_points_are_used(files, capsys):
    assert main(["score", files["front"], "--speed", str(SPEED), "--points", "B11,B12",
                 "--json"]) == 0
    (line,) = _json_lines(capsys.readouterr().out)
    assert line["detector"] == "kalman" and line["damper"] in {"none", "11", "12", "21", "22"}
    assert not set(line) & ESTIMATE_KEYS  # front points alone cannot give the speed


def test_no_speed_is_estimated_from_the_front_rear_delay(files, capsys):
    assert main(["score", files["bare"], "--json"]) == 0
    (line,) = _json_lines(capsys.readouterr().out)
    assert line["damper"] == "none"
    assert line["speed_source"] == "estimated from the front-rear delay"
    assert line["speed_kmh"] == line["speed_estimate_kmh"]
    # The simulated record ran at SPEED; the estimate's own uncertainty bounds the error.
    assert abs(line["speed_kmh"] - SPEED) <= max(line["speed_uncertainty_kmh"], 0.03 * SPEED)


def test_a_given_speed_far_off_is_warned_about_and_kept(files, capsys):
    assert main(["score", files["bare"], "--speed", str(1.08 * SPEED), "--json"]) == 0
    captured = capsys.readouterr()
    (line,) = _json_lines(captured.out)
    assert line["speed_kmh"] == pytest.approx(1.08 * SPEED)
    assert abs(line["speed_estimate_kmh"] - SPEED) < abs(line["speed_estimate_kmh"] - 1.08 * SPEED)
    assert "speed_warning" in line and "check the speed" in captured.err


def test_a_failed_damper_does_not_raise_a_speed_warning(files, capsys):
    from damperwatch.datasets.csvio import read_csv
    from damperwatch.detectors.speed import estimate_speed

    # The four-equal-corners filters alone are far off on this record (the bias the
    # verdict's filters remove); otherwise the test would prove nothing.
    naive = estimate_speed(read_csv(files["failed11-bare"]))
    assert abs(naive.speed_kmh / SPEED - 1) > 0.04
    assert main(["score", files["failed11"], "--json"]) == 0
    captured = capsys.readouterr()
    (line,) = _json_lines(captured.out)
    assert line["damper"] == "11" and line["speed_kmh"] == SPEED
    assert "speed_warning" not in line and "check the speed" not in captured.err
    assert line["speed_filters"].startswith("damper 11 at")
    assert abs(line["speed_estimate_kmh"] / SPEED - 1) < 0.015


def test_no_speed_and_a_failed_damper_is_scored_at_the_failed_bogies_speed(files, capsys):
    assert main(["score", files["failed11-bare"], "--json"]) == 0
    (line,) = _json_lines(capsys.readouterr().out)
    assert line["damper"] == "11" and line["remaining_fraction"] < 0.3
    assert line["speed_source"] == "estimated from the front-rear delay"
    assert line["speed_kmh"] == line["speed_estimate_kmh"]
    assert abs(line["speed_kmh"] / SPEED - 1) < 0.015


def test_units_g_give_the_same_verdict(files, capsys):
    main(["score", files["failed21"], "--speed", str(SPEED), "--json"])
    main(["score", files["g"], "--speed", str(SPEED), "--units", "g", "--json"])
    a, b = _json_lines(capsys.readouterr().out)
    assert a["damper"] == b["damper"] == "21"
    assert a["scores"] == pytest.approx(b["scores"], abs=1e-6)


@pytest.mark.parametrize("argv, message", [
    (["--speed", "0"], "--speed"),
    (["--speed", "120", "--detector", "classifier"], "--model"),
    (["--speed", "120", "--skip", "-1"], "--skip"),
    (["--speed", "120", "--points", "B33"], "B33"),
    (["--speed", "120", "--model", "nothing.skops"], "does not exist"),
])
def test_bad_options_are_one_line_and_exit_2(files, capsys, argv, message):
    code = main(["score", files["healthy"], *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_file_without_speed_names_both_ways_to_give_it(files, tmp_path, capsys):
    """Front points alone cannot give the speed (no front-rear delay)."""
    text = "\n".join(line for line in open(files["front"]) if not line.startswith("#"))
    (tmp_path / "nospeed.csv").write_text(text)
    assert main(["score", str(tmp_path / "nospeed.csv"), "--points", "B11,B12"]) == 2
    err = capsys.readouterr().err
    assert "--speed" in err and "speed_kmh column" in err and "Traceback" not in err


def test_the_files_own_speed_line_is_used(files, capsys):
    """write_csv records the speed as '# speed_kmh: 120': no --speed needed, and
    --speed does not override it."""
    assert main(["score", files["failed21"], "--json"]) == 0
    (a,) = _json_lines(capsys.readouterr().out)
    assert a["speed_kmh"] == SPEED and a["speed_source"] == "header" and a["damper"] == "21"
    assert main(["score", files["failed21"], "--speed", "60", "--json"]) == 0
    (b,) = _json_lines(capsys.readouterr().out)
    assert b["speed_kmh"] == SPEED and b["scores"] == a["scores"]


@pytest.fixture(scope="module")
def classifier_model(tmp_path_factory):
    spec = DatasetSpec(levels=(0.0, 0.4), speeds=(100.0, 120.0, 140.0), synthesis=("gaussian",),
                       cross_level=(0.3e-3,), healthy_repeats=2, realisations=2, length=1200.0,
                       seed=51)
    det = make_detector("classifier").fit([record_for(spec, i) for i in range(spec.n_records)])
    return str(save_detector(det, tmp_path_factory.mktemp("model") / "clf.skops"))


def test_trained_model_is_used(files, classifier_model, capsys):
    code = main(["score", files["healthy"], files["failed21"], "--speed", str(SPEED),
                 "--model", classifier_model, "--json"])
    lines = _json_lines(capsys.readouterr().out)
    assert code == 0
    assert [d["detector"] for d in lines] == ["classifier", "classifier"]
    assert [d["damper"] for d in lines] == ["none", "21"]


def test_model_and_detector_or_points_must_agree(files, classifier_model, capsys):
    assert main(["score", files["healthy"], "--speed", "120", "--model", classifier_model,
                 "--detector", "rms"]) == 2
    assert "holds a classifier detector" in capsys.readouterr().err
    assert main(["score", files["healthy"], "--speed", "120", "--model", classifier_model,
                 "--points", "B21,B22"]) == 2
    assert "trained on points" in capsys.readouterr().err
