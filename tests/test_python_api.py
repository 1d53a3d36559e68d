"""The Python API: Record <-> DataFrame, the detectors package's exports, the README example."""

import re
from pathlib import Path

import numpy as np
import pytest

from damperwatch.datasets.csvio import write_csv
from damperwatch.exceptions import InputDataError
from damperwatch.records import Record
from damperwatch.simulators import DamperState, TrackSettings, simulate

pd = pytest.importorskip("pandas")

README = Path(__file__).resolve().parents[1] / "README.md"


def _record(n=1000, fs=500.0, trace=None):
    rng = np.random.default_rng(0)
    return Record(rng.normal(size=(2, n)), fs, ("B11", "B12"), None if trace is not None
                  else 140.0, 0.5, {}, trace)


def test_dataframe_round_trip():
    rec = _record()
    df = rec.to_dataframe()
    assert list(df.columns) == ["B11", "B12"] and df.index.name == "time_s"
    back = Record.from_dataframe(df, speed_kmh=140.0, analysis_start=0.5)
    np.testing.assert_array_equal(back.accelerations, rec.accelerations)
    assert back.fs == pytest.approx(rec.fs, rel=1e-12)
    assert (back.channels, back.speed_kmh, back.analysis_start) == (rec.channels, 140.0, 0.5)


def test_dataframe_round_trip_with_a_speed_trace():
    trace = np.linspace(80.0, 140.0, 1000)
    rec = _record(trace=trace)
    df = rec.to_dataframe()
    assert "speed_kmh" in df.columns
    back = Record.from_dataframe(df, analysis_start=0.5)
    np.testing.assert_array_equal(back.speed_trace, trace)
    # speed_kmh is the mean over the analysis window (samples 250 on)
    assert back.speed_kmh == pytest.approx(trace[250:].mean(), rel=1e-12)


def test_dataframe_without_time_needs_fs():
    df = pd.DataFrame({"B21": np.sin(np.arange(100)), "B22": np.cos(np.arange(100))})
    with pytest.raises(InputDataError, match="fs="):
        Record.from_dataframe(df)
    assert Record.from_dataframe(df, fs=200.0).duration == pytest.approx(0.5)


@pytest.mark.parametrize("frame, words", [
    (lambda: pd.DataFrame({"acc_fl": [1.0, 2.0]}), ["acc_fl", "rename"]),
    (lambda: pd.DataFrame({"B11": [1.0, np.nan]}), ["NaN"]),
    (lambda: pd.DataFrame({"time_s": [0.0, 0.1, 0.3], "B11": [1.0, 2.0, 3.0]}), ["uneven"]),
])
def test_dataframe_errors(frame, words):
    with pytest.raises(InputDataError) as info:
        Record.from_dataframe(frame(), fs=10.0)
    for word in words:
        assert word in str(info.value)


def test_detectors_package_exports_its_public_api():
    import damperwatch.detectors as d

    for name in ("load_detector", "make_detector", "Detection", "save_detector",
                 "DamperDetector", "LABELS", "available_detectors"):
        assert name in d.__all__
        assert getattr(d, name) is not None
    assert d.make_detector("rms").name == "rms"


def test_trusted_types_come_from_the_detector_classes():
    from damperwatch.detectors.classifiers import ClassifierDetector
    from damperwatch.detectors.persistence import COMMON_TRUSTED_TYPES, trusted_types

    types = trusted_types()
    assert set(ClassifierDetector.trusted_types) <= set(types)
    assert set(COMMON_TRUSTED_TYPES) <= set(types)
    assert "damperwatch.detectors.kalman.KalmanDetector" in types
    assert "builtins.eval" not in types


def test_readme_example_scores_a_measured_file(tmp_path, monkeypatch, capsys):
    """The README's Python example, run as written on a simulated 'measurement'
    (lead-in cut off, as a logger would record it) of a bogie with damper 21 at 0.2."""
    text = README.read_text()
    block = re.search(r"### Scoring a measured file\n\n```python\n(.*?)```", text, re.S)
    assert block, "README example not found"
    rec = simulate(140.0, DamperState({"21": 0.2}), track=TrackSettings(length=1000.0), seed=4)
    start = int(np.ceil(rec.analysis_start * rec.fs))
    measured = rec.window(start, rec.n_samples).select(["B11", "B12", "B21", "B22"])
    # the logger sees gravity on top: the example removes the mean
    measured = Record(measured.accelerations + 9.81, measured.fs, measured.channels, 140.0)
    write_csv(measured, tmp_path / "measured.csv")
    monkeypatch.chdir(tmp_path)
    exec(compile(block.group(1), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "failed damper: 21" in out


def test_without_pandas_the_error_says_how_to_install(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"damperwatch\[pandas\]"):
        _record().to_dataframe()


def test_record_window_and_distance():
    trace = np.full(1000, 72.0)  # 20 m/s
    rec = _record(trace=trace)
    assert rec.distance[-1] == pytest.approx(999 / 500.0 * 20.0)
    w = rec.window(100, 600)
    assert w.n_samples == 500 and w.analysis_start == pytest.approx(0.3)
    assert w.speed_kmh == pytest.approx(72.0)
    with pytest.raises(InputDataError):
        rec.window(600, 100)
