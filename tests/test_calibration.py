"""Calibration on healthy runs: record counts, the tail margin, identification, the command."""

from __future__ import annotations

import math

import numpy as np
import pytest

from damperwatch.cli import main
from damperwatch.datasets.csvio import write_csv
from damperwatch.detectors.calibration import (
    MIN_IDENTIFY_POINTS,
    calibrate,
    check_calibration_records,
    identify_bogie,
    noise_margin,
    required_records,
    tail_margin,
)
from damperwatch.detectors.registry import make_detector
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators import BogieParameters, DamperState, TrackSettings, simulate


def test_required_records():
    assert required_records(0.01) == 30
    assert required_records(0.001) == 300
    assert required_records(0.2) == 30
    with pytest.raises(ParameterError):
        required_records(0.0)


def test_tail_margin_recovers_an_exponential_quantile():
    """For exponential evidence the fit is exact in law: the 1 % point is ln(100)."""
    e = np.random.default_rng(0).exponential(1.0, 30000) - 3.0
    assert tail_margin(e, 0.01) == pytest.approx(math.log(100.0) - 3.0, rel=0.03)


def test_tail_margin_errs_high_for_a_bounded_tail():
    """Uniform evidence on (-1, 0.5): the true 1 % point is 0.485; the exponential tail
    over-estimates it (fewer false alarms, never more)."""
    e = np.random.default_rng(1).uniform(-1.0, 0.5, 3000)
    assert tail_margin(e, 0.01) > 0.485
    # all-negative evidence: the margin is floored at 0
    assert tail_margin(e - 100.0, 0.01) == 0.0


def test_noise_margin_recovers_a_normal_quantile():
    """Evidence N(0, s^2) per record, halves N(e, 2 s^2) each around the record's mean: the
    kernel mixture is N(0, 2 s^2) (the kernels' own noise counted once more), so the 1 %
    point is sqrt(2) s z_0.99."""
    from scipy.stats import norm

    rng = np.random.default_rng(3)
    n, s = 4000, 0.7
    mean = np.zeros(n)
    # halves h1, h2 with e = (h1 + h2) / 2 and var(h1 - h2) = 4 s^2
    d = rng.normal(0.0, 2 * s, n)
    common = mean + rng.normal(0.0, s, n)
    half = np.column_stack([common + d / 2, common - d / 2])
    m = noise_margin(common, half, np.full(n, 3000), 0.01)
    assert m == pytest.approx(np.sqrt(2) * s * norm.ppf(0.99), rel=0.05)
    # the same with records half as long has twice the variance per record
    assert noise_margin(common, half, np.full(n, 1500), 0.01) == pytest.approx(m, rel=1e-9)
    assert noise_margin(common - 50.0, half - 50.0, np.full(n, 3000), 0.01) == 0.0


def _noise_records(n, seconds, speed=120.0):
    rng = np.random.default_rng(2)
    return [Record(rng.normal(size=(4, int(seconds * 500))), 500.0,
                   ("B11", "B12", "B21", "B22"), speed) for _ in range(n)]


def test_too_few_or_too_short_records_name_how_many_are_needed():
    with pytest.raises(InputDataError, match="at least 30 healthy records"):
        check_calibration_records(_noise_records(29, 20.0), 0.01)
    # 120 km/h for 10 s = 333 m < 500 m: they do not count
    with pytest.raises(InputDataError, match="30 more are shorter"):
        check_calibration_records(_noise_records(30, 10.0), 0.01)
    assert len(check_calibration_records(_noise_records(30, 20.0), 0.01)) == 30


@pytest.fixture(scope="module")
def healthy_runs():
    """30 healthy 800 m runs of a bogie with c_b 8 % above Table 1, gaussian track."""
    params = BogieParameters().with_changes(c_b=9050.0 * 1.08)
    out = []
    for seed in range(30):
        rec = simulate((100.0, 120.0, 140.0)[seed % 3], DamperState(), params,
                       track=TrackSettings(length=800.0, synthesis="gaussian",
                                           cross_level_sigma=0.5e-3), seed=seed)
        start = math.ceil(rec.analysis_start * rec.fs)
        out.append(rec.window(start, rec.n_samples))
    return params, out


def test_rms_calibration_keeps_the_vehicle_and_sets_the_margin(healthy_runs):
    params, runs = healthy_runs
    cal = calibrate(runs, "rms", params=params)
    assert cal.detector.params == params and cal.history == []
    assert cal.n_records == 30 and cal.margin >= make_detector("rms").margin
    # no healthy calibration run is called failed once the margin is set
    assert np.all(cal.detector.predict(runs) == "none")


@pytest.mark.parametrize("points", [("B21", "B22"), ("B", "B21", "B22")])
def test_kalman_calibration_takes_the_tabled_margin_of_its_points(healthy_runs, points):
    """``margin=None`` (the point set's tabled margin) is a margin to keep, not an error:
    the default rule keeps it unless a calibration run needs more, and no calibration
    run is then called failed.  Two or three points identify nothing by default (from
    two the iteration runs off, from three the common scale walks): the vehicle file's
    bogie is kept."""
    from damperwatch.detectors.point_margins import table_margin

    assert len(points) < MIN_IDENTIFY_POINTS == 4
    params, runs = healthy_runs
    cal = calibrate(runs, "kalman", points=points, params=params)
    assert cal.history == [] and cal.params == params
    tabled = table_margin(points)
    scale = cal.detector.get_params()["temperature"]
    assert cal.margin == pytest.approx(max(tabled, (cal.evidence.max() + 1e-6) * scale))
    assert cal.detector.margin_ == pytest.approx(cal.margin)
    closest = [runs[i] for i in np.argsort(cal.evidence)[-3:]]
    assert np.all(cal.detector.predict(closest) == "none")


def test_kalman_identifies_the_damping_constant(healthy_runs):
    """Starting from Table 1, three refits move c_b to the bogie's own (+8 %)."""
    _, runs = healthy_runs

    def make(p):
        return make_detector("kalman", params=p)

    found, history = identify_bogie(runs[:3], make, BogieParameters(), max_iterations=3)
    assert len(history) >= 2
    assert found.c_b / 9050.0 == pytest.approx(1.08, abs=0.03)


def _write_runs(folder, runs):
    paths = []
    for i, rec in enumerate(runs):
        path = folder / f"healthy{i}.csv"
        write_csv(rec, path)
        paths.append(str(path))
    return paths


def _calibrate_command(tmp_path, healthy_runs, *options):
    """``damperwatch calibrate`` on the runs with their vehicle file: exit status, model
    path, CSV paths."""
    params, runs = healthy_runs
    paths = _write_runs(tmp_path, runs)
    vehicle = tmp_path / "bogie.toml"
    vehicle.write_text(f"c_b = {params.c_b!r}\n")
    model = tmp_path / "bogie.skops"
    status = main(["calibrate", *paths, "-o", str(model), *options, "--vehicle", str(vehicle)])
    return status, model, paths


def test_calibrate_command(tmp_path, healthy_runs, capsys):
    status, model, paths = _calibrate_command(tmp_path, healthy_runs, "--detector", "rms")
    assert status == 0 and model.exists() and "decision margin" in capsys.readouterr().out
    assert main(["score", paths[0], "--model", str(model), "--json"]) == 0
    assert '"damper": "none"' in capsys.readouterr().out


def test_too_few_files_and_an_interrupted_calibration_write_nothing(tmp_path, healthy_runs,
                                                                     capsys, monkeypatch):
    _, runs = healthy_runs
    paths = _write_runs(tmp_path, runs)
    model = tmp_path / "m.skops"
    assert main(["calibrate", *paths[:12], "-o", str(model)]) == 2
    err = capsys.readouterr().err
    assert "at least 30" in err and err.count("\n") == 1 and not model.exists()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("damperwatch.detectors.calibration.calibrate", interrupted)
    assert main(["calibrate", *paths, "-o", str(model), "--detector", "rms"]) == 130
    assert not model.exists() and list(tmp_path.glob("*.skops*")) == []


def test_calibrate_command_kalman_on_one_axle(tmp_path, healthy_runs, capsys):
    """The Kalman bank on B21,B22 calibrates (it failed with a TypeError before), keeps the
    vehicle file's bogie and says why."""
    status, model, _ = _calibrate_command(tmp_path, healthy_runs, "--points", "B21,B22")
    out = capsys.readouterr().out
    assert status == 0 and model.exists()
    assert "kept from the vehicle file" in out and "B21,B22" in out
