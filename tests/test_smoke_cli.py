"""Command-line contract of ``simulate`` and ``modes``."""

import numpy as np

from damperwatch.cli import main


def test_simulate_writes_csv_matching_the_python_api(tmp_path, capsys):
    from damperwatch.simulators import TrackSettings, simulate

    out = tmp_path / "run.csv"
    assert main(["simulate", "--speed", "120", "--seed", "3", "--length", "600",
                 "-o", str(out)]) == 0
    # after the "# key: value" metadata lines (speed, lead-in)
    lines = [ln for ln in out.read_text().splitlines() if not ln.startswith("#")]
    table = np.loadtxt(lines[1:], delimiter=",")
    header = lines[0]
    assert header == "time_s,B,B11,B12,B21,B22"
    record = simulate(120.0, seed=3, track=TrackSettings(length=600))
    np.testing.assert_allclose(table[:, 1:].T, record.accelerations, rtol=1e-7, atol=1e-9)
    assert "B21" in capsys.readouterr().out


def test_user_errors_exit_2_without_output(tmp_path, capsys):
    out = tmp_path / "never.csv"
    assert main(["simulate", "--damper", "13=0.4", "-o", str(out)]) == 2
    assert main(["simulate", "--fs", "20", "-o", str(out)]) == 2
    assert main(["simulate", "--damper", "11=1.5", "-o", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "fs >=" in err


def test_modes_prints_frame_modes(capsys):
    assert main(["modes"]) == 0
    text = capsys.readouterr().out
    for label in ("frame bounce", "frame pitch", "frame roll", "wheelset roll", "rail"):
        assert label in text
