"""Recorded accelerations as CSV: ``time_s,B,B11,B12,B21,B22`` (s; m/s^2)."""

from __future__ import annotations

import os

import numpy as np

from damperwatch.atomic import atomic_output
from damperwatch.records import Record

__all__ = ["write_csv"]


def write_csv(record: Record, path: str | os.PathLike, overwrite: bool = True) -> None:
    """Write a record as CSV with a ``time_s`` column and one column per point.

    Parameters
    ----------
    record : Record
        Accelerations [m/s^2], shape (n_channels, n_samples).
    path : path-like
        Output file; written atomically (complete or not at all).
    overwrite : bool
        Replace an existing file (default True).
    """
    table = np.column_stack([record.time, record.accelerations.T])
    header = ",".join(("time_s", *record.channels))
    with atomic_output(path, overwrite) as tmp:
        np.savetxt(tmp, table, delimiter=",", header=header, comments="", fmt="%.9g")
