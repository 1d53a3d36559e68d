"""The monitoring history: one row per scored file, in a SQLite database.

Several ``damperwatch score --history`` processes may append to one database at
once: it runs in WAL mode (readers never block the writer), every connection
waits up to ``busy_timeout`` seconds for a lock, and each file's row is written
in its own ``BEGIN IMMEDIATE`` transaction, so a write that fails leaves the
database exactly as it was.  A file already in the history for the same
vehicle (same SHA-256) is not added twice.  The schema is described in
``docs/monitoring.md``; its version is kept in the table ``damperwatch_schema``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import math
import os
import sqlite3
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

from damperwatch.exceptions import DamperwatchError, InputDataError

__all__ = ["DAMPERS", "SCHEMA_VERSION", "HistoryError", "RunRow", "append_run", "file_sha256",
           "file_time", "normalise_time", "open_history", "parse_time", "read_runs"]

#: Version of the history schema written by this package.
SCHEMA_VERSION = 1
#: Dampers with a column each (corner names).
DAMPERS: tuple[str, ...] = ("11", "12", "21", "22")
_CLASSES = ("none", *DAMPERS)
#: Seconds a connection waits for another process's lock before giving up.
DEFAULT_BUSY_TIMEOUT = 30.0

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS damperwatch_schema (
    version INTEGER NOT NULL,
    created TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY,
    vehicle_id TEXT NOT NULL,
    time TEXT NOT NULL,
    file_name TEXT NOT NULL,
    file_sha256 TEXT NOT NULL,
    speed_kmh REAL NOT NULL,
    detector TEXT NOT NULL,
    model_sha256 TEXT,
    points TEXT NOT NULL,
    verdict TEXT NOT NULL,
    fault_score REAL NOT NULL,
    {", ".join(f"score_{c} REAL NOT NULL" for c in _CLASSES)},
    {", ".join(f"remaining_{d} REAL NOT NULL" for d in DAMPERS)},
    {", ".join(f"llr_{d} REAL NOT NULL" for d in DAMPERS)},
    added TEXT NOT NULL,
    UNIQUE (vehicle_id, file_sha256)
);
CREATE INDEX IF NOT EXISTS runs_vehicle_time ON runs (vehicle_id, time);
"""


class HistoryError(DamperwatchError):
    """The history database cannot be used: foreign, newer, locked, or a bad value for it."""


@dataclass(frozen=True)
class RunRow:
    """One scored file of one vehicle.

    Attributes
    ----------
    vehicle_id : str
        The vehicle (bogie) the record was measured on.
    time : str
        When the run started, ISO 8601 in UTC (:func:`normalise_time`).
    file_name : str
        The scored file's name as given.
    file_sha256 : str
        SHA-256 of the file's bytes (hex).
    speed_kmh : float
        Running speed [km/h].
    detector : str
        Detector name ("rms", "kalman", "classifier").
    model_sha256 : str or None
        SHA-256 of the model file, None without one.
    points : str
        Measured points the detector used, comma-separated.
    verdict : str
        The single-run verdict: "none" or the failed damper.
    fault_score : float
        ``1 - P(none)`` of the single run.
    scores : dict of str to float
        Class scores over "none", "11", "12", "21", "22".
    remaining : dict of str to float
        Estimated remaining damping of each damper, fraction of c_b.
    llr : dict of str to float
        Per-damper log-likelihood ratio against healthy (nats;
        :mod:`damperwatch.monitoring.evidence`).
    """

    vehicle_id: str
    time: str
    file_name: str
    file_sha256: str
    speed_kmh: float
    detector: str
    model_sha256: str | None
    points: str
    verdict: str
    fault_score: float
    scores: dict
    remaining: dict
    llr: dict

    def values(self) -> dict:
        """Column name to value, in the ``runs`` table's naming."""
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if f.name not in ("scores", "remaining", "llr")}
        out.update({f"score_{c}": float(self.scores[c]) for c in _CLASSES})
        out.update({f"remaining_{d}": float(self.remaining[d]) for d in DAMPERS})
        out.update({f"llr_{d}": float(self.llr[d]) for d in DAMPERS})
        return out


def normalise_time(text: str) -> str:
    """An ISO 8601 date-time in UTC, ``YYYY-MM-DDTHH:MM:SS[.ffffff]+00:00``.

    A time without a zone is taken as UTC; a trailing ``Z`` means UTC.

    Parameters
    ----------
    text : str
        E.g. ``"2026-03-01T08:15:00+01:00"``, ``"2026-03-01 07:15Z"``, ``"2026-03-01"``.

    Raises
    ------
    HistoryError
        If ``text`` is not an ISO 8601 date or date-time.
    """
    raw = str(text).strip()
    try:
        value = _dt.datetime.fromisoformat(raw[:-1] + "+00:00" if raw.endswith(("Z", "z"))
                                           else raw)
    except ValueError:
        raise HistoryError(f"time {text!r} is not ISO 8601; write it like "
                           "2026-03-01T08:15:00+01:00 (a time without a zone is UTC)") from None
    if value.tzinfo is None:
        value = value.replace(tzinfo=_dt.timezone.utc)
    return value.astimezone(_dt.timezone.utc).isoformat()


def parse_time(text: str) -> _dt.datetime:
    """The ``datetime`` (UTC) of a stored time (see :func:`normalise_time`).

    Parameters
    ----------
    text : str
        An ISO 8601 date-time.
    """
    return _dt.datetime.fromisoformat(normalise_time(text))


def file_time(path: str | os.PathLike, given: str | None = None) -> str:
    """When a recorded file's run started, ISO 8601 UTC.

    ``given`` (``score --time``) if set; else a ``# start_time: ...`` line among
    the file's leading ``#`` lines; else the file's modification time.

    Parameters
    ----------
    path : path-like
        The CSV file.
    given : str, optional
        A time to use instead.

    Raises
    ------
    HistoryError
        If the time found is not ISO 8601 (the message names where it came from).
    """
    if given is not None:
        return normalise_time(given)
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if not line.lstrip().startswith("#"):
                break
            key, sep, value = line.lstrip()[1:].partition(":")
            if sep and key.strip().lower() == "start_time":
                try:
                    return normalise_time(value.strip())
                except HistoryError as exc:
                    raise HistoryError(f"{path}: '# start_time' line: {exc}; or pass "
                                       "--time") from None
    mtime = os.stat(path).st_mtime
    return _dt.datetime.fromtimestamp(mtime, _dt.timezone.utc).isoformat()


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes.

    Parameters
    ----------
    path : path-like
        The file.
    """
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fail(path, exc: sqlite3.Error, busy_timeout: float) -> HistoryError:
    text = str(exc)
    if "locked" in text or "busy" in text:
        return HistoryError(f"history {str(path)!r} is locked by another process (waited "
                            f"{busy_timeout:g} s); retry when it is free")
    if "not a database" in text or "malformed" in text or "encrypted" in text:
        return HistoryError(f"{str(path)!r} is not a damperwatch history (not an SQLite "
                            "database); give another history file (score --history DB, "
                            "trend DB)")
    return HistoryError(f"history {str(path)!r}: {text}")


def _check_schema(con: sqlite3.Connection, path) -> bool:
    """True if the database holds a usable history; False if it is empty (no tables)."""
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    if not tables:
        return False
    if not {"damperwatch_schema", "runs"} <= tables:
        raise HistoryError(f"{str(path)!r} is an SQLite database but not a damperwatch history "
                           "(no damperwatch_schema table); give another history file "
                           "(score --history DB, trend DB)")
    row = con.execute("SELECT max(version) FROM damperwatch_schema").fetchone()
    if row is None or row[0] is None:
        raise HistoryError(f"{str(path)!r} has no schema version; it is not a damperwatch "
                           "history")
    if int(row[0]) > SCHEMA_VERSION:
        raise HistoryError(f"history {str(path)!r} has schema version {row[0]}, newer than "
                           f"this damperwatch's {SCHEMA_VERSION}; upgrade damperwatch")
    return True


@contextlib.contextmanager
def open_history(path: str | os.PathLike, create: bool = True,
                 busy_timeout: float = DEFAULT_BUSY_TIMEOUT) -> Iterator[sqlite3.Connection]:
    """Open (and if needed create) a history database; checks its schema.

    Parameters
    ----------
    path : path-like
        The SQLite file.
    create : bool
        Create the file and its tables if missing; False opens read-only and a
        missing file is an error.
    busy_timeout : float
        Seconds to wait for another process's lock [s].

    Yields
    ------
    sqlite3.Connection
        In autocommit mode (``isolation_level=None``); callers open their own
        transactions.

    Raises
    ------
    HistoryError
        Not a damperwatch history, a newer schema, locked, or missing (``create=False``).
    """
    path = Path(path)
    if path.is_dir():
        raise HistoryError(f"history {str(path)!r} is a directory; give a database file")
    if not create and not path.is_file():
        raise HistoryError(f"no history database {str(path)!r}; make one with "
                           "damperwatch score ... --history FILE --vehicle-id ID")
    if create and not path.parent.is_dir():
        raise HistoryError(f"cannot create history {str(path)!r}: folder "
                           f"{str(path.parent)!r} does not exist")
    try:
        if create:
            con = sqlite3.connect(path, timeout=busy_timeout, isolation_level=None)
        else:
            con = _reader(path, busy_timeout)
    except sqlite3.Error as exc:
        raise _fail(path, exc, busy_timeout) from None
    try:
        con.execute(f"PRAGMA busy_timeout = {int(busy_timeout * 1000)}")
        has = _check_schema(con, path)
        if not has:
            if not create:
                raise HistoryError(f"{str(path)!r} is an empty database, not a damperwatch "
                                   "history")
            con.execute("BEGIN IMMEDIATE")
            try:
                # One statement at a time: executescript would commit the transaction.
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        con.execute(statement)
                if con.execute("SELECT count(*) FROM damperwatch_schema").fetchone()[0] == 0:
                    con.execute("INSERT INTO damperwatch_schema VALUES (?, ?)",
                                (SCHEMA_VERSION, _now()))
                con.execute("COMMIT")
            except BaseException:
                if con.in_transaction:
                    con.execute("ROLLBACK")
                raise
        if create:
            # WAL: readers never block the writer; several appenders take turns.
            mode = con.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise HistoryError(f"history {str(path)!r} cannot use WAL mode (got {mode}); "
                                   "put it on a local file system")
        yield con
    except sqlite3.Error as exc:
        raise _fail(path, exc, busy_timeout) from None
    finally:
        con.close()


def _reader(path: Path, busy_timeout: float) -> sqlite3.Connection:
    """A connection that cannot write the history.

    Read-write with ``query_only`` where the file may be written: the last
    connection to close then folds the write-ahead log back and removes the
    ``-wal`` and ``-shm`` files, which a ``mode=ro`` connection cannot.  On a
    read-only file or folder, ``mode=ro``.
    """
    if os.access(path, os.W_OK) and os.access(path.parent, os.W_OK):
        con = sqlite3.connect(path, timeout=busy_timeout, isolation_level=None)
        con.execute("PRAGMA query_only = ON")
        return con
    return sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True,
                           timeout=busy_timeout, isolation_level=None)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _check_row(row: RunRow) -> None:
    if not str(row.vehicle_id).strip():
        raise HistoryError("vehicle id is empty; give --vehicle-id ID")
    normalise_time(row.time)
    numbers = [row.speed_kmh, row.fault_score, *(row.scores[c] for c in _CLASSES),
               *(row.remaining[d] for d in DAMPERS)]
    if not all(math.isfinite(float(v)) for v in numbers):
        raise InputDataError(f"{row.file_name}: non-finite speed, score or remaining fraction; "
                             "not added to the history")
    if any(math.isnan(float(row.llr[d])) for d in DAMPERS):
        raise InputDataError(f"{row.file_name}: NaN log-likelihood ratio; not added")


def append_run(con: sqlite3.Connection, row: RunRow) -> bool:
    """Add one run in its own transaction, unless that file is already in for that vehicle.

    Parameters
    ----------
    con : sqlite3.Connection
        From :func:`open_history`.
    row : RunRow
        The run.

    Returns
    -------
    bool
        True if added, False if the same file (SHA-256) was already in the
        vehicle's history.

    Raises
    ------
    HistoryError
        Locked past the busy timeout, or the write failed (the database is
        left as it was).
    """
    _check_row(row)
    values = row.values()
    values["time"] = normalise_time(row.time)
    values["added"] = _now()
    names = ", ".join(values)
    marks = ", ".join(f":{k}" for k in values)
    try:
        con.execute("BEGIN IMMEDIATE")
        try:
            seen = con.execute("SELECT 1 FROM runs WHERE vehicle_id = ? AND file_sha256 = ?",
                               (row.vehicle_id, row.file_sha256)).fetchone()
            if seen is None:
                con.execute(f"INSERT INTO runs ({names}) VALUES ({marks})", values)
            con.execute("COMMIT")
        except BaseException:
            if con.in_transaction:
                con.execute("ROLLBACK")
            raise
    except sqlite3.Error as exc:
        timeout = con.execute("PRAGMA busy_timeout").fetchone()[0] / 1000.0
        raise _fail("the history", exc, timeout) from None
    return seen is None


def read_runs(path: str | os.PathLike, vehicle_id: str | None = None,
              busy_timeout: float = DEFAULT_BUSY_TIMEOUT) -> dict[str, list[RunRow]]:
    """Every vehicle's runs, in time order (ties: order of addition).

    Parameters
    ----------
    path : path-like
        The history database (opened read-only).
    vehicle_id : str, optional
        Only this vehicle.
    busy_timeout : float
        Seconds to wait for a lock [s].

    Returns
    -------
    dict of str to list of RunRow
        Vehicles in sorted order.

    Raises
    ------
    HistoryError
        Missing, foreign or newer database; a vehicle id with no runs.
    """
    with open_history(path, create=False, busy_timeout=busy_timeout) as con:
        con.row_factory = sqlite3.Row
        query = "SELECT * FROM runs"
        args: Sequence = ()
        if vehicle_id is not None:
            query += " WHERE vehicle_id = ?"
            args = (vehicle_id,)
        rows = con.execute(query + " ORDER BY id", args).fetchall()
        if vehicle_id is not None and not rows:
            known = [r[0] for r in con.execute(
                "SELECT DISTINCT vehicle_id FROM runs ORDER BY vehicle_id LIMIT 20")]
            raise HistoryError(f"no runs of vehicle {vehicle_id!r} in {str(path)!r} (it has "
                               f"{', '.join(map(repr, known)) or 'no runs'})")
    out: dict[str, list[RunRow]] = {}
    for r in rows:
        run = RunRow(
            vehicle_id=r["vehicle_id"], time=r["time"], file_name=r["file_name"],
            file_sha256=r["file_sha256"], speed_kmh=r["speed_kmh"], detector=r["detector"],
            model_sha256=r["model_sha256"], points=r["points"], verdict=r["verdict"],
            fault_score=r["fault_score"],
            scores={c: r[f"score_{c}"] for c in _CLASSES},
            remaining={d: r[f"remaining_{d}"] for d in DAMPERS},
            llr={d: r[f"llr_{d}"] for d in DAMPERS})
        out.setdefault(run.vehicle_id, []).append(run)
    for runs in out.values():
        # Stable sort by instant: rows added in the same second keep their order.
        runs.sort(key=lambda run: parse_time(run.time))
    return dict(sorted(out.items()))
