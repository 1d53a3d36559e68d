"""The monitoring history store: schema, duplicates, bad databases, bad times, concurrency."""

import sqlite3
import subprocess
import sys
import textwrap

import pytest

from damperwatch.monitoring.store import (
    DAMPERS,
    SCHEMA_VERSION,
    HistoryError,
    RunRow,
    append_run,
    file_time,
    normalise_time,
    open_history,
    read_runs,
)


def make_row(i: int, vehicle: str = "V1", time: str | None = None) -> RunRow:
    if time is None:
        time = f"2026-01-01T00:{i // 60:02d}:{i % 60:02d}Z"
    return RunRow(vehicle_id=vehicle, time=time,
                  file_name=f"run{i}.csv", file_sha256=f"{i:064x}", speed_kmh=100.0 + i,
                  detector="kalman", model_sha256=None, points="B11,B12,B21,B22",
                  verdict="none", fault_score=0.1,
                  scores={"none": 0.9, "11": 0.025, "12": 0.025, "21": 0.025, "22": 0.025},
                  remaining={d: 0.97 for d in DAMPERS}, llr={d: -120.0 - i for d in DAMPERS})


def count(path) -> int:
    con = sqlite3.connect(path)
    try:
        return con.execute("SELECT count(*) FROM runs").fetchone()[0]
    finally:
        con.close()


def test_round_trip_and_time_order(tmp_path):
    db = tmp_path / "h.sqlite"
    with open_history(db) as con:
        # Added out of time order, and one in another zone (+01:00 is an hour earlier).
        assert append_run(con, make_row(2))
        assert append_run(con, make_row(1))
        assert append_run(con, make_row(3, time="2026-01-01T00:30:00+01:00"))
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    runs = read_runs(db)["V1"]
    assert [r.file_name for r in runs] == ["run3.csv", "run1.csv", "run2.csv"]
    assert runs[0].time == "2025-12-31T23:30:00+00:00"
    assert runs[1].llr == {d: -121.0 for d in DAMPERS}
    assert runs[1].scores["none"] == 0.9 and runs[1].model_sha256 is None


def test_reading_leaves_no_write_ahead_log_and_cannot_write(tmp_path):
    db = tmp_path / "h.sqlite"
    with open_history(db) as con:
        assert append_run(con, make_row(1))
    assert read_runs(db)["V1"][0].file_name == "run1.csv"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.sqlite"]
    with open_history(db, create=False) as con, pytest.raises(sqlite3.OperationalError,
                                                               match="readonly"):
        con.execute("DELETE FROM runs")
    assert count(db) == 1


def test_duplicate_file_not_added_twice(tmp_path):
    db = tmp_path / "h.sqlite"
    with open_history(db) as con:
        assert append_run(con, make_row(1))
        assert not append_run(con, make_row(1))  # same SHA-256, same vehicle
        assert append_run(con, make_row(1, vehicle="V2"))  # another vehicle: its own row
    assert count(db) == 2


def test_schema_version_table(tmp_path):
    db = tmp_path / "h.sqlite"
    with open_history(db):
        pass
    con = sqlite3.connect(db)
    assert con.execute("SELECT version FROM damperwatch_schema").fetchall() == [(SCHEMA_VERSION,)]
    con.execute("INSERT INTO damperwatch_schema VALUES (?, 'later')", (SCHEMA_VERSION + 1,))
    con.commit()
    con.close()
    with pytest.raises(HistoryError, match="newer"):
        with open_history(db):
            pass


def test_not_a_history(tmp_path):
    text = tmp_path / "notes.sqlite"
    text.write_text("these are not the runs you are looking for\n" * 100)
    with pytest.raises(HistoryError, match="not a damperwatch history"):
        with open_history(text):
            pass
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE customers (name TEXT)")
    con.commit()
    con.close()
    with pytest.raises(HistoryError, match="not a damperwatch history"):
        with open_history(other):
            pass
    with pytest.raises(HistoryError, match="no history database"):
        read_runs(tmp_path / "missing.sqlite")


def test_locked_database(tmp_path):
    db = tmp_path / "h.sqlite"
    with open_history(db):
        pass
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    try:
        with pytest.raises(HistoryError, match="locked"):
            with open_history(db, busy_timeout=0.2) as con:
                append_run(con, make_row(1))
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert count(db) == 0


def test_failed_write_leaves_database_as_it_was(tmp_path):
    db = tmp_path / "h.sqlite"
    with open_history(db) as con:
        append_run(con, make_row(1))
        con.execute("CREATE TRIGGER boom BEFORE INSERT ON runs WHEN NEW.vehicle_id = 'boom' "
                    "BEGIN SELECT RAISE(ABORT, 'disk on fire'); END")
        with pytest.raises(HistoryError, match="disk on fire"):
            append_run(con, make_row(2, vehicle="boom"))
        assert not con.in_transaction
        assert append_run(con, make_row(3))  # still usable
    assert count(db) == 2


@pytest.mark.parametrize("bad", ["yesterday", "2026-13-01", "01/02/2026 10:00", ""])
def test_bad_time(bad, tmp_path):
    with pytest.raises(HistoryError, match="not ISO 8601"):
        normalise_time(bad)
    with pytest.raises(HistoryError, match="not ISO 8601"):
        with open_history(tmp_path / "h.sqlite") as con:
            append_run(con, make_row(1, time=bad))


def test_file_time_sources(tmp_path):
    f = tmp_path / "r.csv"
    f.write_text("# start_time: 2026-02-03T04:05:06+02:00\n# other: x\ntime_s,B\n0,0\n")
    assert file_time(f) == "2026-02-03T02:05:06+00:00"
    assert file_time(f, "2026-01-01") == "2026-01-01T00:00:00+00:00"
    g = tmp_path / "g.csv"
    g.write_text("time_s,B\n0,0\n")
    import os
    os.utime(g, (1767225600, 1767225600))  # 2026-01-01T00:00:00Z
    assert file_time(g) == "2026-01-01T00:00:00+00:00"
    h = tmp_path / "h.csv"
    h.write_text("# start_time: soon\ntime_s,B\n0,0\n")
    with pytest.raises(HistoryError, match="start_time"):
        file_time(h)


WRITER = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from test_monitoring_store import make_row
    from damperwatch.monitoring.store import append_run, open_history
    offset = int(sys.argv[1])
    with open_history(sys.argv[2]) as con:
        for i in range(offset, offset + 40):
            append_run(con, make_row(i))
            if i % 2:
                append_run(con, make_row(i))  # a duplicate, in the same race
""")


def test_concurrent_appends_from_two_processes(tmp_path):
    import pathlib
    db = tmp_path / "h.sqlite"
    script = WRITER.format(tests=str(pathlib.Path(__file__).parent))
    # Both processes also race to create the database.
    procs = [subprocess.Popen([sys.executable, "-c", script, str(off), str(db)],
                              stderr=subprocess.PIPE, text=True) for off in (0, 20)]
    errors = [p.communicate(timeout=120)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errors
    # Runs 0-59, runs 20-39 written by both: each once.
    assert count(db) == 60
    runs = read_runs(db)["V1"]
    assert sorted(int(r.file_sha256, 16) for r in runs) == list(range(60))
