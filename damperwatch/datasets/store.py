"""Reading a dataset file: :func:`open_dataset` and :class:`Dataset`.

The schema is in :mod:`damperwatch.datasets.schema` and ``docs/datasets.md``;
writing is :mod:`damperwatch.datasets.writer`'s job.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from damperwatch.datasets.schema import (
    FORMAT,
    FORMAT_VERSION,
    check_filters,
    check_format,
    open_h5,
)
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.exceptions import InputDataError
from damperwatch.records import Record

__all__ = ["FORMAT", "FORMAT_VERSION", "Dataset", "open_dataset"]


def _decode_labels(table: np.ndarray, done: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for name in table.dtype.names:
        column = table[name]
        if column.dtype.kind == "S":
            column = column.astype(str)
            column[~done] = ""
        elif column.dtype.kind == "f":
            column = column.copy()
            column[~done] = np.nan
        else:
            column = column.copy()
            column[~done] = -1
        out[name] = column
    return out


class Dataset:
    """A dataset file opened for reading; use :func:`open_dataset`.

    Parameters
    ----------
    path : path-like
        The dataset file.
    allow_incomplete : bool
        Accept a file whose generation did not finish.

    Attributes
    ----------
    path : Path
    spec : DatasetSpec
        The settings that generated it.
    fs : float
        Sampling rate [Hz].
    channels : tuple of str
        Point names, the middle axis of the accelerations.
    labels : dict of str to ndarray, each shape (n_records,)
        Label columns; rows of records not yet done hold NaN, "" or -1.
    done : ndarray of bool, shape (n_records,)
    complete : bool
        True only if the generation finished.
    killed : bool
        The last writer stopped without closing the file (killed, power loss);
        the next generation run recovers its records.
    version : str
        damperwatch version that wrote the file.
    """

    def __init__(self, path: str | os.PathLike, allow_incomplete: bool = False) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise InputDataError(f"dataset file {str(self.path)!r} does not exist")
        self._file = open_h5(self.path, "r")
        try:
            check_format(self._file, self.path)
            attrs = self._file.attrs
            self.spec = DatasetSpec.from_dict(json.loads(attrs["spec"]))
            self.fs = float(attrs["fs"])
            self.channels = tuple(str(c) for c in attrs["channels"])
            self.units = str(attrs["units"])
            self.version = str(attrs["damperwatch_version"])
            self.compression = str(attrs["compression"])
            self._acc = self._file["accelerations"]
            check_filters(self._acc, self.path)
            self.done = self._file["done"][()] == 1
            self.complete = bool(attrs["complete"]) and bool(self.done.all())
            self.killed = bool(attrs.get("writer_open", 0)) and not self.complete
            self.labels = _decode_labels(self._file["labels"][()], self.done)
        except InputDataError:  # already a message that names the problem and the fix
            self._file.close()
            raise
        except (KeyError, ValueError, TypeError) as exc:
            self._file.close()
            what = exc.args[0] if exc.args else type(exc).__name__
            raise InputDataError(
                f"{str(self.path)!r} carries damperwatch's format attributes but its contents "
                f"are damaged or incomplete ({str(what)[:120]}); regenerate it with damperwatch "
                "generate") from None
        except BaseException:
            self._file.close()
            raise
        if not self.complete and not allow_incomplete:
            self._file.close()
            raise InputDataError(
                f"{str(self.path)!r} is incomplete: {int(self.done.sum())} of {len(self.done)} "
                "records were written (the generation was interrupted); run the same "
                "generate command again to finish it, or open it with allow_incomplete=True "
                "to use the records written so far")

    # ------------------------------------------------------------ basics
    def __len__(self) -> int:
        return len(self.done)

    @property
    def n_done(self) -> int:
        """Number of records written."""
        return int(self.done.sum())

    def __repr__(self) -> str:
        state = "complete" if self.complete else f"incomplete, {self.n_done} done"
        return (f"<Dataset {str(self.path)!r}: {len(self)} records ({state}), "
                f"channels {list(self.channels)}, fs {self.fs:g} Hz>")

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------- selecting
    def select(self, **filters) -> np.ndarray:
        """Indices of the (done) records whose labels match every filter.

        Parameters
        ----------
        **filters
            ``column=value``: a scalar (equality; floats to 1e-9 relative), a
            ``(low, high)`` tuple (inclusive range), a list or set (any of), or a
            callable taking the column array and returning a boolean mask.

        Returns
        -------
        ndarray of int
            Ascending record indices.

        Examples
        --------
        >>> ds.select(speed_kmh=140, failed="21")            # doctest: +SKIP
        >>> ds.select(level=(0.0, 0.4), synthesis=["gaussian"])  # doctest: +SKIP
        """
        mask = self.done.copy()
        for name, wanted in filters.items():
            if name not in self.labels:
                raise InputDataError(
                    f"unknown label column {name!r}; columns are {sorted(self.labels)}")
            mask &= _match(self.labels[name], wanted, name)
        return np.flatnonzero(mask)

    def _indices(self, indices) -> np.ndarray:
        if indices is None:
            return np.flatnonzero(self.done)
        idx = np.atleast_1d(np.asarray(indices))
        if idx.dtype == bool:
            if idx.shape != self.done.shape:
                raise InputDataError(
                    f"boolean mask has shape {idx.shape}, the dataset has {len(self)} records")
            idx = np.flatnonzero(idx)
        if idx.size and (idx.dtype.kind not in "iu" or idx.min() < 0 or idx.max() >= len(self)):
            raise InputDataError(
                f"record indices must be integers in [0, {len(self)}), got {indices!r}")
        if not self.done[idx].all():
            missing = idx[~self.done[idx]]
            raise InputDataError(
                f"record(s) {missing[:5].tolist()} are not written yet (incomplete dataset)")
        return idx.astype(np.int64)

    def label_row(self, index: int) -> dict:
        """Labels of one record as plain Python values.

        Parameters
        ----------
        index : int
            Record index.
        """
        return {name: col[index].item() for name, col in self.labels.items()}

    # ------------------------------------------------------------ reading
    def record(self, index: int) -> Record:
        """Record ``index`` as a :class:`Record` (float64, lead-in marked).

        ``metadata`` holds ``labels`` (the label row), ``failed``, ``index`` and
        ``dataset`` (the file path).

        Parameters
        ----------
        index : int
            Record index (a done record).
        """
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise InputDataError(f"record index must be an integer, got {index!r}")
        (i,) = self._indices([int(index)])
        labels = self.label_row(i)
        acc = self._acc[i, :, :labels["n_samples"]].astype(np.float64)
        meta = {"labels": labels, "failed": labels["failed"], "index": int(i),
                "dataset": str(self.path)}
        ramp = self.spec.speed_ramp
        if ramp:
            # The speed of a ramp record is known in closed form from its label.
            from damperwatch.simulators.variable_speed import SpeedProfile

            v0 = labels["speed_kmh"]
            plan = SpeedProfile.ramp(v0, v0 + ramp, self.spec.length)
            trace = plan.motion(np.arange(acc.shape[1]) / self.fs)[1] * 3.6
            return Record(acc, self.fs, self.channels, None, labels["analysis_start"], meta,
                          trace)
        return Record(acc, self.fs, self.channels, labels["speed_kmh"], labels["analysis_start"],
                      meta)

    def records(self, indices=None) -> Iterator[Record]:
        """Records lazily, one at a time (all done records by default).

        Parameters
        ----------
        indices : array_like of int or bool mask, optional
            Records to read, in that order.
        """
        for i in self._indices(indices):
            yield self.record(int(i))

    def __iter__(self) -> Iterator[Record]:
        return self.records()

    def arrays(self, indices=None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Accelerations and labels of several records as arrays.

        Parameters
        ----------
        indices : array_like of int or bool mask, optional
            Records to read, in that order (default: every done record).

        Returns
        -------
        X : ndarray, shape (n, n_channels, n_samples), float32
            Accelerations [m/s^2]; ``n_samples`` is the longest selected record,
            shorter (faster) records are padded with NaN after their
            ``labels["n_samples"]``.  Lead-in included: samples before
            ``labels["analysis_start"] * fs`` are lead-in.
        labels : dict of str to ndarray, each shape (n,)
        """
        idx = self._indices(indices)
        lengths = self.labels["n_samples"][idx]
        width = int(lengths.max()) if idx.size else 0
        X = np.empty((idx.size, len(self.channels), width), dtype=np.float32)
        for k, i in enumerate(idx):
            self._acc.read_direct(X, np.s_[i, :, :width], np.s_[k])
        return X, {name: col[idx] for name, col in self.labels.items()}

    def counts(self, column: str = "failed") -> dict:
        """Number of done records per value of a label column.

        Parameters
        ----------
        column : str
            A label column, e.g. ``"failed"`` or ``"speed_kmh"``.
        """
        if column not in self.labels:
            raise InputDataError(
                f"unknown label column {column!r}; columns are {sorted(self.labels)}")
        values, counts = np.unique(self.labels[column][self.done], return_counts=True)
        return {v.item(): int(c) for v, c in zip(values, counts)}


def _match(column: np.ndarray, wanted, name: str) -> np.ndarray:
    if callable(wanted):
        mask = np.asarray(wanted(column))
        if mask.shape != column.shape or mask.dtype != bool:
            raise InputDataError(
                f"filter for {name!r} must return a boolean array of shape {column.shape}")
        return mask
    if isinstance(wanted, tuple):
        if len(wanted) != 2 or column.dtype.kind not in "fiu":
            raise InputDataError(
                f"a tuple filter for {name!r} must be (low, high) on a numeric column")
        low, high = wanted
        return (column >= low) & (column <= high)
    if isinstance(wanted, (list, set, frozenset, np.ndarray)):
        mask = np.zeros(column.shape, dtype=bool)
        for value in wanted:
            mask |= _match(column, value, name)
        return mask
    if column.dtype.kind == "f":
        if not isinstance(wanted, (int, float, np.number)) or isinstance(wanted, bool):
            raise InputDataError(f"filter for {name!r} must be a number, got {wanted!r}")
        if math.isnan(wanted):
            return np.isnan(column)
        return np.isclose(column, wanted, rtol=1e-9, atol=0.0)
    if column.dtype.kind in "iu":
        return column == wanted
    return column == str(wanted)


def open_dataset(path: str | os.PathLike, allow_incomplete: bool = False) -> Dataset:
    """Open a dataset file for reading.

    Parameters
    ----------
    path : path-like
        A file written by :func:`~damperwatch.datasets.generate`.
    allow_incomplete : bool
        Open a file whose generation was interrupted (only its done records
        can be read).  Default False: an incomplete file is an error.

    Returns
    -------
    Dataset
        Use as a context manager: ``with open_dataset(p) as ds: ...``.

    Raises
    ------
    InputDataError
        Missing, foreign, damaged or (by default) incomplete file.
    """
    return Dataset(path, allow_incomplete=allow_incomplete)
