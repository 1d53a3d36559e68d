"""The one call ``damperwatch score --history`` makes after each scored file."""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

from damperwatch.monitoring.evidence import run_evidence
from damperwatch.monitoring.store import (
    DEFAULT_BUSY_TIMEOUT,
    HistoryError,
    RunRow,
    append_run,
    file_sha256,
    file_time,
    normalise_time,
    open_history,
)
from damperwatch.records import Record

__all__ = ["HistoryWriter", "history_payload"]


class HistoryWriter:
    """Append scored runs of one vehicle to a history database.

    Use as a context manager: the database is opened (created if missing) and
    its schema checked on entry, so a foreign, newer or locked database is
    reported before any file is scored.

    Parameters
    ----------
    path : path-like
        The history database (SQLite).
    vehicle_id : str or None
        The vehicle the files were recorded on; None: each file's own
        (``# vehicle_id:`` line, read into ``record.metadata``).
    detector : DamperDetector
        The fitted detector that scores the files.
    model : path-like, optional
        The model file the detector came from (its SHA-256 is stored).
    time : str, optional
        ISO 8601 start time for every file (else each file's own, see
        :func:`~damperwatch.monitoring.store.file_time`).
    busy_timeout : float
        Seconds to wait for another process's lock [s].
    """

    def __init__(self, path: str | os.PathLike, vehicle_id: str | None, detector,
                 model: str | os.PathLike | None = None, time: str | None = None,
                 busy_timeout: float = DEFAULT_BUSY_TIMEOUT) -> None:
        self.path = Path(path)
        self.vehicle_id = str(vehicle_id).strip() if vehicle_id is not None else None
        if self.vehicle_id == "":
            raise HistoryError("--vehicle-id is empty; give the vehicle the files were "
                               "recorded on")
        self.detector = detector
        self.model_sha256 = file_sha256(model) if model is not None else None
        self.time = normalise_time(time) if time is not None else None
        self.busy_timeout = busy_timeout
        self._context = None
        self._con: sqlite3.Connection | None = None

    def __enter__(self) -> HistoryWriter:
        self._context = open_history(self.path, busy_timeout=self.busy_timeout)
        self._con = self._context.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        context, self._context, self._con = self._context, None, None
        if context is not None:
            context.__exit__(*exc)

    def add(self, file: str | os.PathLike, record: Record) -> bool:
        """Score ``record`` (the contents of ``file``) for the history and append its row.

        Parameters
        ----------
        file : path-like
            The scored file (hashed; its name and start time are stored).
        record : Record
            The record read from it, as scored.

        Returns
        -------
        bool
            False if the file was already in the vehicle's history.
        """
        return self.append(history_payload(self.detector, file, record, self.time))

    def append(self, payload: dict) -> bool:
        """Append the row of a :func:`history_payload` (computed here or in a worker).

        Parameters
        ----------
        payload : dict
            From :func:`history_payload` with this writer's detector.

        Returns
        -------
        bool
            False if the file was already in the vehicle's history.
        """
        if self._con is None:
            raise HistoryError("HistoryWriter.append called outside its 'with' block")
        payload = dict(payload)
        own = payload.pop("file_vehicle_id", None)
        vehicle = self.vehicle_id or own
        if not vehicle:
            raise HistoryError(f"{payload['file_name']}: no vehicle id; pass --vehicle-id ID "
                               "or give the file a '# vehicle_id:' line")
        row = RunRow(vehicle_id=vehicle, model_sha256=self.model_sha256, **payload)
        return append_run(self._con, row)


def history_payload(detector, file: str | os.PathLike, record: Record,
                    time: str | None = None) -> dict:
    """Everything a history row needs from one scored file, except the vehicle and model.

    A plain dict, so that a worker process that read and scored the file can
    return it to the process that writes the history.

    Parameters
    ----------
    detector : DamperDetector
        The fitted detector that scored the file.
    file : path-like
        The scored file (hashed; its name and start time are stored).
    record : Record
        The record read from it, as scored.
    time : str, optional
        ISO 8601 start time overriding the file's own.

    Returns
    -------
    dict
        :class:`~damperwatch.monitoring.store.RunRow` fields but ``vehicle_id``
        and ``model_sha256``, and ``file_vehicle_id`` (the file's own, or None).
    """
    evidence = run_evidence(detector, [record])[0]
    points = getattr(detector, "points_", None) or getattr(detector, "points", ())
    # A start time the reader found in the file's metadata, else the file's own lines.
    meta_time = record.metadata.get("start_time") if time is None else None
    when = normalise_time(str(meta_time)) if meta_time else file_time(file, time)
    own = record.metadata.get("vehicle_id")
    return {"file_vehicle_id": None if own is None else str(own), "time": when,
            "file_name": str(file), "file_sha256": file_sha256(file),
            "speed_kmh": float(record.speed_kmh), "detector": detector.name,
            "points": ",".join(points), "verdict": evidence.verdict,
            "fault_score": evidence.fault_score, "scores": evidence.scores,
            "remaining": evidence.remaining, "llr": evidence.llr}
