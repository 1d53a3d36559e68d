"""damperwatch trend (the JSON contract, figures) and score --history, end to end."""

import json
import sqlite3

import numpy as np
import pytest

from damperwatch.cli import main
from damperwatch.monitoring.store import DAMPERS, RunRow, append_run, open_history

BASE = {"11": 0.95, "12": 0.97, "21": 1.0, "22": 0.99}


def row(vehicle, k, remaining):
    return RunRow(vehicle_id=vehicle, time=f"2026-02-{1 + k // 24:02d}T{k % 24:02d}:00:00Z",
                  file_name=f"{vehicle}-{k}.csv", file_sha256=f"{vehicle}{k:060d}",
                  speed_kmh=120.0, detector="kalman", model_sha256=None,
                  points="B11,B12,B21,B22", verdict="none", fault_score=0.0,
                  scores={"none": 1.0, **{d: 0.0 for d in DAMPERS}}, remaining=remaining,
                  llr={d: -100.0 for d in DAMPERS})


@pytest.fixture()
def history(tmp_path):
    rng = np.random.default_rng(0)
    db = tmp_path / "h.sqlite"
    rows = []
    for k in range(30):  # vehicle A: damper 21 loses 0.15 of c_b from run 25 on
        rem = {d: BASE[d] + 0.01 * rng.standard_normal() for d in DAMPERS}
        if k >= 25:
            rem["21"] -= 0.15
        rows.append(row("A", k, rem))
    rows += [row("B", k, dict(BASE)) for k in range(5)]
    order = rng.permutation(len(rows))  # added out of time order
    with open_history(db) as con:
        for i in order:
            append_run(con, rows[i])
    return db, rows


def trend_json(capsys, *argv):
    # A 20-run baseline: the fixture's change comes at run 25.
    assert main(["trend", *map(str, argv), "--json", "--reference-runs", "20"]) == 0
    return [json.loads(line) for line in capsys.readouterr().out.splitlines()]


def test_json_contract(history, capsys):
    db, _ = history
    out = trend_json(capsys, db)
    assert [v["vehicle_id"] for v in out] == ["A", "B"]
    a, b = out
    assert set(a) == {"vehicle_id", "runs", "alarms", "dampers"}
    assert a["runs"] == 30 and b["runs"] == 5
    # run counts the vehicle's runs from 0 in time order; two runs of evidence are needed.
    assert a["alarms"] == [{"damper": "21", "run": 26, "time": "2026-02-02T02:00:00+00:00",
                            "file": "A-26.csv"}]
    assert list(a["dampers"]) == list(DAMPERS)
    for state in a["dampers"].values():
        assert set(state) == {"status", "remaining_fraction", "runs_since_change"}
        assert state["status"] in ("ok", "watch", "alarm")
    s21 = a["dampers"]["21"]
    # The onset is estimated, from noisy runs: at the change or one run before.
    assert s21["status"] == "alarm" and s21["runs_since_change"] in (5, 6)
    # The mean over the runs since the estimated onset: 5 at 1.0 - 0.15 (and one at 1.0
    # if the onset is placed a run early), within the noise (sd 0.01 per run).
    k = s21["runs_since_change"]
    assert abs(s21["remaining_fraction"] - (5 * 0.85 + (k - 5) * 1.0) / k) < 0.015
    assert all(a["dampers"][d]["status"] == "ok" for d in ("11", "12", "22"))
    assert b["alarms"] == [] and b["dampers"]["11"]["remaining_fraction"] == pytest.approx(0.95)


def test_one_vehicle_and_unknown_vehicle(history, capsys):
    db, _ = history
    out = trend_json(capsys, db, "--vehicle-id", "B")
    assert len(out) == 1 and out[0]["vehicle_id"] == "B"
    assert main(["trend", str(db), "--vehicle-id", "Z"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no runs of vehicle 'Z'" in err[0]


def test_figures_written_once(history, tmp_path, capsys):
    db, _ = history
    figs = tmp_path / "figs"
    assert main(["trend", str(db), "-o", str(figs), "--reference-runs", "20"]) == 0
    out = capsys.readouterr().out
    assert "ALARM damper 21 at run 26" in out
    png = figs / "trend_A.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (figs / "trend_B.png").exists()
    before = png.read_bytes()
    assert main(["trend", str(db), "-o", str(figs)]) == 2  # no --overwrite
    assert "already exists" in capsys.readouterr().err
    assert png.read_bytes() == before
    assert sorted(p.name for p in figs.iterdir()) == ["trend_A.png", "trend_B.png"]


def test_bad_databases(tmp_path, capsys):
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"\x00" * 4096)
    assert main(["trend", str(junk)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a damperwatch history" in err[0]
    assert main(["trend", str(tmp_path / "missing.sqlite")]) == 2
    assert "no history database" in capsys.readouterr().err


@pytest.fixture(scope="module")
def csv_files(tmp_path_factory):
    from damperwatch.datasets.csvio import write_csv
    from damperwatch.monitoring.simulated import simulated_vehicle, vehicle_run

    folder = tmp_path_factory.mktemp("csv")
    vehicle = simulated_vehicle(2)
    paths = []
    for i in range(2):
        path = folder / f"run{i}.csv"
        write_csv(vehicle_run(vehicle, i, length=800.0, speeds=(120.0, 120.0)), path)
        paths.append(path)
    # A start time in the file's metadata line.
    text = paths[1].read_text()
    paths[1].write_text("# start_time: 2026-03-01T08:00:00+01:00\n" + text)
    return paths


def test_score_appends_history(csv_files, tmp_path, capsys):
    db = tmp_path / "h.sqlite"
    files = [str(p) for p in csv_files]
    args = ["score", *files, "--speed", "120", "--skip", "4", "--history", str(db),
            "--vehicle-id", "V7"]
    assert main(args) == 0
    assert main([*args[:-4], *args[-4:]]) == 0  # the same files again: no new rows
    capsys.readouterr()
    con = sqlite3.connect(db)
    got = con.execute("SELECT vehicle_id, file_name, detector, time, remaining_21, llr_21, "
                      "file_sha256 FROM runs ORDER BY id").fetchall()
    con.close()
    assert len(got) == 2 and {g[0] for g in got} == {"V7"} and got[0][2] == "kalman"
    assert got[1][3] == "2026-03-01T07:00:00+00:00"  # from '# start_time', in UTC
    assert all(0 <= g[4] <= 1 and np.isfinite(g[5]) and len(g[6]) == 64 for g in got)
    out = trend_json(capsys, db)
    assert out[0]["runs"] == 2 and out[0]["alarms"] == []


def test_score_history_bad_input(csv_files, tmp_path, capsys):
    f = str(csv_files[0])
    base = ["score", f, "--speed", "120", "--skip", "4"]
    db = str(tmp_path / "h.sqlite")
    cases = [
        ([*base, "--vehicle-id", "V"], "go with --history"),
        ([*base, "--history", db, "--vehicle-id", "V", "--time", "noon"], "not ISO 8601"),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "h.sqlite").exists()  # nothing created by a refused run
    # No --vehicle-id and no '# vehicle_id:' line in the file: that file is refused.
    assert main([*base, "--history", db]) == 2
    assert "no vehicle id; pass --vehicle-id" in capsys.readouterr().err
    con = sqlite3.connect(db)
    assert con.execute("SELECT count(*) FROM runs").fetchone()[0] == 0
    con.close()
    foreign = tmp_path / "f.sqlite"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    assert main([*base, "--history", str(foreign), "--vehicle-id", "V"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a damperwatch history" in err[0]


def test_demo_history_small(tmp_path, monkeypatch):
    import damperwatch.monitoring.demo as demo
    from damperwatch.exceptions import DamperwatchError

    monkeypatch.setattr(demo, "DEMO_HEALTHY_RUNS", 3)
    monkeypatch.setattr(demo, "DEMO_LOSS_RUNS", 2)
    lines = []
    out = demo.demo_history(tmp_path, seed=1, speeds=(120.0,), print_=lines.append)
    assert out["runs"] == 5 and set(out["dampers"]) == set(DAMPERS)
    figure = tmp_path / "trend_demo.png"
    assert figure.read_bytes()[:4] == b"\x89PNG"
    assert len(list((tmp_path / "history").glob("run*.csv"))) == 5
    step = (1.0 - demo.DEMO_FINAL_LEVEL) / 2  # the loss per run over the two loss runs
    assert any(f"then damper 21 losing {step:.1%} of its damping per run" in line
               for line in lines)
    before = figure.read_bytes()
    with pytest.raises(DamperwatchError, match="already exists"):
        demo.demo_history(tmp_path, seed=1, speeds=(120.0,), print_=lines.append)
    assert figure.read_bytes() == before and (tmp_path / "history.sqlite").exists()


def test_trend_reads_each_run_verdict(tmp_path, capsys):
    """A run whose verdict names damper 22 raises no other damper: beside it damper 11's
    estimate drops too (the single-fault bank's cross-talk), and only 22 is alarmed."""
    from dataclasses import replace

    rng = np.random.default_rng(1)
    rows = []
    for k in range(26):
        rem = {d: BASE[d] + 0.01 * rng.standard_normal() for d in DAMPERS}
        if k >= 22:
            rem.update({"22": 0.05, "11": 0.4})
        rows.append(row("A", k, rem))
    db = tmp_path / "h.sqlite"
    with open_history(db) as con:
        for r in rows:
            append_run(con, replace(r, verdict="22") if r.remaining["22"] < 0.5 else r)
    (out,) = trend_json(capsys, db)
    assert [a["damper"] for a in out["alarms"]] == ["22"] and out["alarms"][0]["run"] == 23
    db2 = tmp_path / "h2.sqlite"  # the same estimates with no verdicts: 11 alarms as well
    with open_history(db2) as con:
        for r in rows:
            append_run(con, r)
    (out2,) = trend_json(capsys, db2)
    assert sorted(a["damper"] for a in out2["alarms"]) == ["11", "22"]


def test_baseline_bound_stops_the_alarm_of_a_reference_set_slightly_high(tmp_path, capsys):
    """Runs 0.0175 below a noise-free 20-run reference (spread at its floor 0.015): the mild
    test gains (0.03 / s^2) 0.0175 - 0.03^2 / (2 s^2) = 0.33 nats a run and alarms at
    about the 37th; the bound lowers the baseline by 1.28 s / sqrt(20) = 0.0043, and the
    gain turns to -0.24 nats a run."""
    rows = [row("A", k, dict(BASE)) for k in range(20)]
    rows += [row("A", k, {d: v - 0.0175 for d, v in BASE.items()}) for k in range(20, 65)]
    db = tmp_path / "h.sqlite"
    with open_history(db) as con:
        for r in rows:
            append_run(con, r)
    (plain,) = trend_json(capsys, db)
    assert {a["damper"] for a in plain["alarms"]} == set(DAMPERS)
    assert all(56 <= a["run"] <= 57 for a in plain["alarms"])
    (bound,) = trend_json(capsys, db, "--baseline-bound")
    assert bound["alarms"] == []
    assert all(s["status"] == "ok" for s in bound["dampers"].values())
