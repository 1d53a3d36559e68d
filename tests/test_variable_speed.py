"""Simulation at varying speed: the constant-speed limit, the motion, logged-speed records."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from damperwatch.cli import main
from damperwatch.datasets.csvio import read_csv
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.simulators import DamperState, TrackSettings, simulate
from damperwatch.simulators.variable_speed import SpeedProfile, simulate_varying_speed


def test_constant_speed_equals_the_recurrence_of_simulate():
    """Both run the exact cubic-hold recurrence on the same input: they agree to round-off
    (the documented tolerance of the two exact methods is the cubic hold's, ~1e-5 of the
    peak; the same method on the same input leaves only round-off, < 1e-9)."""
    track = TrackSettings(length=500.0, synthesis="gaussian", cross_level_sigma=0.5e-3)
    damper = DamperState({"12": 0.3}, {"21": 1.04})
    a = simulate(120.0, damper, track=track, seed=5, method="recurrence")
    b = simulate_varying_speed(SpeedProfile.constant(120.0), damper, track=track, seed=5)
    assert b.n_samples == a.n_samples and b.channels == a.channels
    peak = np.abs(a.accelerations).max()
    np.testing.assert_allclose(b.accelerations, a.accelerations, rtol=0, atol=1e-9 * peak)
    assert b.analysis_start == pytest.approx(a.analysis_start, abs=1.5 / a.fs)
    np.testing.assert_allclose(b.speed_trace, 120.0)


@pytest.mark.parametrize("points", [([0.0, 1000.0], [80.0, 140.0]),
                                    ([0.0, 300.0, 600.0, 900.0], [140.0, 60.0, 60.0, 100.0])])
def test_motion_solves_dx_dt_equals_v_of_x(points):
    """The closed-form x(t), v(t) against a numerical solution of dx/dt = v(x)."""
    profile = SpeedProfile(np.array(points[0]), np.array(points[1]))
    t_end = profile.duration(900.0)
    t = np.linspace(0.0, t_end, 400)
    x, v = profile.motion(t)
    ref = solve_ivp(lambda _, y: [profile.at(y[0]) / 3.6], (0.0, t_end), [0.0], t_eval=t,
                    rtol=1e-10, atol=1e-9, max_step=0.05)
    np.testing.assert_allclose(x, ref.y[0], atol=1e-5)
    np.testing.assert_allclose(v, profile.at(x) / 3.6, rtol=1e-9)
    assert x[-1] == pytest.approx(900.0, abs=1e-6)


def test_ramp_record_carries_its_speed():
    rec = simulate_varying_speed(SpeedProfile.ramp(80.0, 140.0, 800.0),
                                 track=TrackSettings(length=800.0), seed=1)
    assert rec.speed_trace[0] == pytest.approx(80.0)
    assert rec.speed_trace[-1] == pytest.approx(140.0, abs=0.1)
    assert np.all(np.diff(rec.speed_trace) > 0)
    # the distance run (integral of the trace) is the track length
    assert rec.distance[-1] == pytest.approx(800.0, abs=0.1)
    start = int(np.ceil(rec.analysis_start * rec.fs))
    assert rec.speed_kmh == pytest.approx(rec.speed_trace[start:].mean())


@pytest.mark.parametrize("distance, speed, words", [
    ([10.0, 100.0], [80.0, 90.0], "start at 0"),
    ([0.0, 100.0], [80.0, 0.0], "(0, 500]"),
    ([0.0, 0.0], [80.0, 90.0], "increase"),
])
def test_bad_profiles(distance, speed, words):
    with pytest.raises(ParameterError, match=words.replace("(", r"\(").replace("]", r"\]")):
        SpeedProfile(np.array(distance), np.array(speed))


def test_ramp_record_is_scored_from_its_speed_column(tmp_path, capsys):
    out = tmp_path / "ramp.csv"
    assert main(["simulate", "--speed", "80:140", "--length", "1000", "--damper", "21=0",
                 "--synthesis", "gaussian", "--cross-level", "0.5", "--seed", "4",
                 "-o", str(out)]) == 0
    assert "speed_kmh column" in capsys.readouterr().out
    rec = read_csv(out)
    assert rec.speed_trace is not None and rec.metadata["speed_source"] == "column"
    assert main(["score", str(out), "--detector", "kalman", "--json"]) == 0
    (line,) = [json.loads(t) for t in capsys.readouterr().out.splitlines() if t.strip()]
    assert line["speed_source"] == "column" and 80.0 < line["speed_kmh"] < 140.0
    assert line["damper"] == "21"


def test_speed_profile_file(tmp_path, capsys):
    prof = tmp_path / "profile.csv"
    prof.write_text("distance_m,speed_kmh\n0,120\n400,90\n")
    out = tmp_path / "run.csv"
    assert main(["simulate", "--speed-profile", str(prof), "--length", "600", "-o",
                 str(out)]) == 0
    rec = read_csv(out)
    assert rec.speed_trace[0] == pytest.approx(120.0) and rec.speed_trace[-1] == \
        pytest.approx(90.0, abs=1e-6)
    prof.write_text("distance,speed\n0,120\n")
    assert main(["simulate", "--speed-profile", str(prof)]) == 2
    assert "distance_m,speed_kmh" in capsys.readouterr().err
    with pytest.raises(InputDataError):
        SpeedProfile.from_csv(tmp_path / "none.csv")
    assert main(["simulate", "--speed", "80:0"]) == 2


def test_ramp_dataset_records_carry_their_speed(tmp_path):
    from damperwatch.datasets import DatasetSpec, generate, open_dataset
    from damperwatch.datasets.generate import record_for

    spec = DatasetSpec(levels=(0.2,), corners=("21",), healthy=False, speeds=(100.0,),
                       length=600.0, speed_ramp=-30.0, seed=4)
    assert DatasetSpec.from_dict(spec.to_dict()) == spec
    direct = record_for(spec, 0)
    assert direct.speed_trace[0] == pytest.approx(100.0)
    assert direct.speed_trace[-1] == pytest.approx(70.0, abs=0.1)
    assert direct.n_samples == spec.n_samples(100.0) == spec.max_samples
    generate(spec, tmp_path / "ramp.h5", n_jobs=1, progress=False)
    with open_dataset(tmp_path / "ramp.h5") as ds:
        stored = ds.record(0)
    # the stored trace is rebuilt from the label in closed form: the simulator's own
    np.testing.assert_allclose(stored.speed_trace, direct.speed_trace, rtol=1e-12)
    np.testing.assert_allclose(stored.accelerations, direct.accelerations, rtol=1e-6,
                               atol=1e-6)
    assert stored.speed_kmh == pytest.approx(direct.speed_kmh)
    with pytest.raises(ParameterError, match="speed_ramp"):
        DatasetSpec(speeds=(60.0,), speed_ramp=-60.0)
