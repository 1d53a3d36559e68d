"""The HDF5 dataset file: its schema, the single writer, and the reader.

Schema (``format = "damperwatch-dataset"``, ``format_version = 1``; see
``docs/datasets.md`` for reading it without damperwatch):

``/accelerations``  float32, shape (n_records, n_channels, max_samples) [m/s^2],
                    one chunk per record, shuffle + deflate (or none);
                    samples past a record's ``n_samples`` are NaN.
``/labels``         compound table, shape (n_records,), one field per label column
                    (:data:`~damperwatch.datasets.labels.LABEL_COLUMNS`).
``/done``           uint8, shape (n_records,): 1 once record i and its labels are
                    on disk.  Only rows with ``done == 1`` are valid.
file attributes     ``format``, ``format_version``, ``damperwatch_version``, ``fs``,
                    ``channels``, ``units``, ``spec`` (JSON), ``parameters`` (JSON),
                    ``n_records``, ``max_samples``, ``compression``, ``complete``
                    (1 only after every record is done).

Crash safety: the label table and the done flags are allocated when the file
is created and then only overwritten in place; the writer puts a record's
chunk and labels on disk, flushes and ``fsync``-s, and only then sets its done
flag.  A killed run therefore leaves records that are either done and valid,
or not done (and regenerated on resume).
"""

from __future__ import annotations

import json
import math
import os
import time
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path

import h5py
import numpy as np

from damperwatch import __version__
from damperwatch.datasets.labels import LABEL_COLUMNS, label_dtype
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.exceptions import DamperwatchError, InputDataError
from damperwatch.records import Record

__all__ = [
    "COMPRESSIONS",
    "FORMAT",
    "FORMAT_VERSION",
    "Dataset",
    "DatasetWriter",
    "encode_chunk",
    "open_dataset",
]

FORMAT = "damperwatch-dataset"
FORMAT_VERSION = 1
#: Chunk compressions: deflate (gzip) level 1 after byte shuffle, or none.  Deflate
#: is the filter every HDF5 reader has (MATLAB, h5py, netCDF, R); lzf is not.
COMPRESSIONS = ("gzip", "none")
_GZIP_LEVEL = 1
#: Seconds between commits (flush + fsync + done flags) of finished records.
COMMIT_INTERVAL = 1.0


def encode_chunk(acc: np.ndarray, max_samples: int, compression: str) -> bytes:
    """One record's chunk as the bytes HDF5 stores (compressed in the worker).

    Parameters
    ----------
    acc : ndarray, shape (n_channels, n_samples)
        Accelerations [m/s^2]; cast to float32 and padded with NaN to ``max_samples``.
    max_samples : int
        Chunk length along time.
    compression : {"gzip", "none"}

    Returns
    -------
    bytes
        The chunk after HDF5's filter pipeline (shuffle, then deflate), so the
        parent can write it with ``write_direct_chunk`` without recompressing.
    """
    chunk = np.full((acc.shape[0], max_samples), np.nan, dtype="<f4")
    chunk[:, :acc.shape[1]] = acc
    if compression == "none":
        return chunk.tobytes()
    shuffled = chunk.view(np.uint8).reshape(-1, 4).T.tobytes()  # HDF5 shuffle filter
    # Run-length matching only: 2.5x faster than level 1's LZ77 search for a chunk
    # 1 % larger (the mantissa bytes are noise; the gain is in the exponent bytes).
    # Still a standard zlib stream that HDF5's deflate filter decodes.
    encoder = zlib.compressobj(_GZIP_LEVEL, zlib.DEFLATED, 15, 8, zlib.Z_RLE)
    return encoder.compress(shuffled) + encoder.flush()


def _early_dcpl() -> h5py.h5p.PropDCID:
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    return dcpl


def _open_h5(path: Path, mode: str) -> h5py.File:
    """Open a file, turning HDF5's errors into messages that say what to do."""
    try:
        return h5py.File(path, mode)
    except FileNotFoundError:
        raise InputDataError(f"dataset file {str(path)!r} does not exist") from None
    except OSError as exc:
        text = str(exc)
        if "lock" in text.lower():
            raise DamperwatchError(
                f"{str(path)!r} is open for writing in another process (is a generation "
                "still running?); wait for it to finish") from None
        if "signature" in text.lower() or "not an hdf5" in text.lower():
            raise InputDataError(f"{str(path)!r} is not an HDF5 file") from None
        raise InputDataError(
            f"{str(path)!r} cannot be opened as HDF5 ({text}); if a generation was killed "
            "while writing it, regenerate it with --overwrite") from None


def _check_format(f: h5py.File, path: Path) -> None:
    if f.attrs.get("format") != FORMAT:
        raise InputDataError(f"{str(path)!r} is not a damperwatch dataset (no format "
                             f"attribute {FORMAT!r})")
    version = int(f.attrs.get("format_version", -1))
    if version != FORMAT_VERSION:
        raise InputDataError(
            f"{str(path)!r} has dataset format version {version}; this damperwatch reads "
            f"version {FORMAT_VERSION}")


class DatasetWriter:
    """The one process that writes a dataset file: creates, resumes, commits.

    Workers compute and compress records; only this object touches the file.
    Use :meth:`create` or :meth:`resume`, then :meth:`write` each record,
    :meth:`commit` now and then, and :meth:`finish` at the end.
    """

    def __init__(self, file: h5py.File, spec: DatasetSpec) -> None:
        self.file = file
        self.spec = spec
        self.path = Path(file.filename)
        self.compression = str(file.attrs["compression"])
        self.max_samples = int(file.attrs["max_samples"])
        self._acc = file["accelerations"]
        self._labels = file["labels"]
        self._done = file["done"]
        self._dtype = self._labels.dtype
        self._pending: list[int] = []
        self._last_commit = time.monotonic()
        self._fd = os.open(self.path, os.O_RDONLY)

    @classmethod
    def create(cls, path: str | os.PathLike, spec: DatasetSpec,
               compression: str = "gzip") -> DatasetWriter:
        """Create a new, empty dataset file for ``spec`` (the file must not exist)."""
        if compression not in COMPRESSIONS:
            raise DamperwatchError(
                f"unknown compression {compression!r}; choose one of {list(COMPRESSIONS)}")
        path = Path(path)
        n, channels, samples = spec.n_records, len(spec.channels), spec.max_samples
        f = h5py.File(path, "x")
        try:
            f.attrs.update({
                "format": FORMAT, "format_version": FORMAT_VERSION,
                "damperwatch_version": __version__, "fs": float(spec.fs),
                "channels": list(spec.channels), "units": "m/s^2",
                "layout": "accelerations[record, channel, sample]",
                "spec": json.dumps(spec.to_dict(), sort_keys=True),
                "parameters": json.dumps(spec.params.to_dict(), sort_keys=True),
                "n_records": n, "max_samples": samples, "compression": compression,
                "complete": 0,
            })
            filters = {"compression": "gzip", "compression_opts": _GZIP_LEVEL,
                       "shuffle": True} if compression == "gzip" else {}
            acc = f.create_dataset("accelerations", (n, channels, samples), dtype="<f4",
                                   chunks=(1, channels, samples), fillvalue=np.nan, **filters)
            acc.attrs.update({"units": "m/s^2", "dims": ["record", "channel", "sample"]})
            labels = f.create_dataset("labels", (n,), dtype=label_dtype(), dcpl=_early_dcpl())
            labels.attrs["units"] = json.dumps({k: v[1] for k, v in LABEL_COLUMNS.items()})
            labels.attrs["descriptions"] = json.dumps({k: v[2] for k, v in LABEL_COLUMNS.items()})
            f.create_dataset("done", (n,), dtype="u1", dcpl=_early_dcpl())
            f.flush()
        except BaseException:
            f.close()
            path.unlink(missing_ok=True)
            raise
        return cls(f, spec)

    @classmethod
    def resume(cls, path: str | os.PathLike, spec: DatasetSpec,
               compression: str | None = None) -> DatasetWriter:
        """Reopen an existing dataset file of the same settings to fill it in.

        Raises
        ------
        DamperwatchError
            If the file is not a dataset, was written by another damperwatch
            version, holds other settings, or another compression was asked for.
        """
        path = Path(path)
        try:
            f = _open_h5(path, "r+")
        except InputDataError as exc:
            raise DamperwatchError(
                f"output file exists and is not a dataset this run can resume ({exc}); choose "
                "another output file or pass --overwrite to replace it") from None
        try:
            try:
                _check_format(f, path)
            except InputDataError as exc:
                raise DamperwatchError(
                    f"output file exists and is not a dataset this run can resume ({exc}); "
                    "choose another output file or pass --overwrite to replace it") from None
            stored = DatasetSpec.from_dict(json.loads(f.attrs["spec"]))
            if stored != spec:
                diff = "; ".join(stored.differences(spec))
                raise DamperwatchError(
                    f"{str(path)!r} holds a dataset with other settings (file vs now: {diff}); "
                    "use the same settings to resume it, another output file, or --overwrite")
            version = str(f.attrs["damperwatch_version"])
            if version != __version__:
                raise DamperwatchError(
                    f"{str(path)!r} was started by damperwatch {version}, this is "
                    f"{__version__}: resuming would mix simulator versions; use --overwrite")
            stored_compression = str(f.attrs["compression"])
            if compression is not None and compression != stored_compression:
                raise DamperwatchError(
                    f"{str(path)!r} uses compression {stored_compression!r}, not "
                    f"{compression!r}; resume with the same compression or use --overwrite")
        except BaseException:
            f.close()
            raise
        return cls(f, spec)

    def missing(self) -> np.ndarray:
        """Indices of the records not yet done, ascending."""
        return np.flatnonzero(self._done[()] == 0)

    def write(self, index: int, chunk: bytes, labels: Sequence) -> None:
        """Write one record's encoded chunk; its label row follows at the next commit."""
        self._acc.id.write_direct_chunk((int(index), 0, 0), chunk, filter_mask=0)
        self._pending.append((int(index), tuple(labels)))
        if time.monotonic() - self._last_commit >= COMMIT_INTERVAL:
            self.commit()

    def commit(self) -> None:
        """Write the pending label rows, put everything on disk, then mark it done.

        Rows are written in runs of consecutive indices: one HDF5 call per run
        instead of one per record (a per-record call costs about 1 ms).
        """
        if self._pending:
            pending = sorted(dict(self._pending).items())  # a record written twice: last wins
            index = np.array([i for i, _ in pending])
            rows = np.array([row for _, row in pending], dtype=self._dtype)
            runs = np.flatnonzero(np.diff(index) != 1) + 1
            bounds = list(zip([0, *runs.tolist()], [*runs.tolist(), index.size]))
            for a, b in bounds:
                self._labels[index[a]:index[a] + b - a] = rows[a:b]
            self.file.flush()
            os.fsync(self._fd)  # data and labels before the flags, even across a power loss
            for a, b in bounds:
                self._done[index[a]:index[a] + b - a] = 1
            self.file.flush()
            self._pending.clear()
        self._last_commit = time.monotonic()

    def finish(self) -> bool:
        """Commit; if every record is done, set ``complete = 1``.  Returns completeness."""
        self.commit()
        complete = bool(np.all(self._done[()] == 1))
        if complete and not self.file.attrs["complete"]:
            self.file.attrs["complete"] = 1
            self.file.flush()
            os.fsync(self._fd)
        return complete

    def close(self) -> None:
        """Commit what is written and close the file."""
        if self.file.id.valid:
            self.commit()
            self.file.close()
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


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
    version : str
        damperwatch version that wrote the file.
    """

    def __init__(self, path: str | os.PathLike, allow_incomplete: bool = False) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise InputDataError(f"dataset file {str(self.path)!r} does not exist")
        self._file = _open_h5(self.path, "r")
        try:
            _check_format(self._file, self.path)
            attrs = self._file.attrs
            self.spec = DatasetSpec.from_dict(json.loads(attrs["spec"]))
            self.fs = float(attrs["fs"])
            self.channels = tuple(str(c) for c in attrs["channels"])
            self.units = str(attrs["units"])
            self.version = str(attrs["damperwatch_version"])
            self.compression = str(attrs["compression"])
            self._acc = self._file["accelerations"]
            self.done = self._file["done"][()] == 1
            self.complete = bool(attrs["complete"]) and bool(self.done.all())
            self.labels = _decode_labels(self._file["labels"][()], self.done)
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
        """Labels of one record as plain Python values."""
        return {name: col[index].item() for name, col in self.labels.items()}

    # ------------------------------------------------------------ reading
    def record(self, index: int) -> Record:
        """Record ``index`` as a :class:`Record` (float64, lead-in marked).

        ``metadata`` holds ``labels`` (the label row), ``failed``, ``index`` and
        ``dataset`` (the file path).
        """
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise InputDataError(f"record index must be an integer, got {index!r}")
        (i,) = self._indices([int(index)])
        labels = self.label_row(i)
        acc = self._acc[i, :, :labels["n_samples"]].astype(np.float64)
        return Record(acc, self.fs, self.channels, labels["speed_kmh"], labels["analysis_start"],
                      {"labels": labels, "failed": labels["failed"], "index": int(i),
                       "dataset": str(self.path)})

    def records(self, indices=None) -> Iterator[Record]:
        """Records lazily, one at a time (all done records by default)."""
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
        """Number of done records per value of a label column."""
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
