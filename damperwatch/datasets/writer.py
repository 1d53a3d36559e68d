"""The single writer of a dataset file: create, resume, commit, recover a killed run.

Crash safety.  The label table, the done flags and the chunk checksums are
allocated when the file is created and afterwards only overwritten in place.
A record's compressed chunk is written as it arrives; at each commit (about
once a second) the pending label rows and checksums are written, HDF5 is
flushed, the file is ``fsync``-ed, and only then are the records' done flags
set.  A killed run therefore leaves records that are done and on disk, or not
done.

A killed writer may also leave HDF5's chunk index partly newer than the file's
space accounting (index entries written between commits point past the end
the file records), and writing on into such a file could let a new chunk
overwrite an old one.  So the writer marks the file ``writer_open = 1`` while
it works and clears the mark on a clean close; a resume that finds the mark
set copies every done chunk whose CRC-32 still matches into a fresh file,
replaces the old one with it, and regenerates the rest.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
import zlib
from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np

from damperwatch import __version__
from damperwatch.datasets.labels import LABEL_COLUMNS, label_dtype
from damperwatch.datasets.schema import (
    COMPRESSIONS,
    DEFAULT_COMPRESSION,
    FORMAT,
    FORMAT_VERSION,
    check_format,
    chunk_filters,
    early_dcpl,
    open_h5,
)
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.exceptions import DamperwatchError, InputDataError

__all__ = ["COMMIT_INTERVAL", "DatasetWriter"]

#: Seconds between commits (labels, flush, fsync, done flags) of finished records.
COMMIT_INTERVAL = 1.0


def _writeback_starter():
    """Linux's ``sync_file_range``, to start writing a file's dirty pages without waiting.

    Returns the C function, or None where it is not available.
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        function = ctypes.CDLL(None, use_errno=True).sync_file_range
    except (OSError, AttributeError):
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint]
    function.restype = ctypes.c_int
    return function


#: ``SYNC_FILE_RANGE_WRITE``: start the writeback of the dirty pages, do not wait for it.
_SYNC_FILE_RANGE_WRITE = 2


def _not_resumable(exc: Exception) -> DamperwatchError:
    return DamperwatchError(
        f"output file exists and is not a dataset this run can resume ({exc}); choose another "
        "output file or pass --overwrite to replace it")


def _new_file(path: Path, spec: DatasetSpec, compression: str) -> h5py.File:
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
            "complete": 0, "writer_open": 1,
        })
        acc = f.create_dataset("accelerations", (n, channels, samples), dtype="<f4",
                               chunks=(1, channels, samples), fillvalue=np.nan,
                               **chunk_filters(compression))
        acc.attrs.update({"units": "m/s^2", "dims": ["record", "channel", "sample"]})
        labels = f.create_dataset("labels", (n,), dtype=label_dtype(), dcpl=early_dcpl())
        labels.attrs["units"] = json.dumps({k: v[1] for k, v in LABEL_COLUMNS.items()})
        labels.attrs["descriptions"] = json.dumps({k: v[2] for k, v in LABEL_COLUMNS.items()})
        f.create_dataset("done", (n,), dtype="u1", dcpl=early_dcpl())
        f.create_dataset("chunk_crc32", (n,), dtype="<u4", dcpl=early_dcpl())
        f.flush()
    except BaseException:
        f.close()
        path.unlink(missing_ok=True)
        raise
    return f


class DatasetWriter:
    """The one process that writes a dataset file.

    Workers compute and compress records; only this object touches the file.
    Use :meth:`create` or :meth:`resume`, then :meth:`write` each record
    (commits happen by themselves about once a second), :meth:`finish` at the
    end, and :meth:`close` (or a ``with`` block).

    Parameters
    ----------
    file : h5py.File
        The dataset file, open for writing (use :meth:`create` or :meth:`resume`).
    spec : DatasetSpec
        Its settings.

    Attributes
    ----------
    recovered : int or None
        After a resume of a killed run: how many done records were kept.
    """

    def __init__(self, file: h5py.File, spec: DatasetSpec) -> None:
        self.file = file
        self.spec = spec
        self.path = Path(file.filename)
        self.compression = str(file.attrs["compression"])
        self.max_samples = int(file.attrs["max_samples"])
        self.recovered: int | None = None
        self._acc = file["accelerations"]
        self._labels = file["labels"]
        self._done = file["done"]
        self._crc = file["chunk_crc32"]
        self._dtype = self._labels.dtype
        self._pending: list[tuple[int, tuple, int]] = []
        self._last_commit = time.monotonic()
        self._fd = os.open(self.path, os.O_RDONLY)
        self._writeback = _writeback_starter()
        self._mark_open(1)

    def _mark_open(self, value: int) -> None:
        self.file.attrs["writer_open"] = value
        self.file.flush()
        os.fsync(self._fd)

    @classmethod
    def create(cls, path: str | os.PathLike, spec: DatasetSpec,
               compression: str = DEFAULT_COMPRESSION) -> DatasetWriter:
        """Create a new, empty dataset file for ``spec`` (the file must not exist).

        Parameters
        ----------
        path : path-like
            The file to create.
        spec : DatasetSpec
            The settings; they size the datasets and go into the attributes.
        compression : str
            Chunk compression, one of
            :data:`~damperwatch.datasets.schema.COMPRESSIONS`.
        """
        if compression not in COMPRESSIONS:
            raise DamperwatchError(
                f"unknown compression {compression!r}; choose one of {list(COMPRESSIONS)}")
        return cls(_new_file(Path(path), spec, compression), spec)

    @classmethod
    def resume(cls, path: str | os.PathLike, spec: DatasetSpec,
               compression: str | None = None) -> DatasetWriter:
        """Reopen an existing dataset file of the same settings to fill it in.

        If its last writer was killed, first recover its done records into a
        fresh file (see the module docstring); ``recovered`` then says how many.

        Parameters
        ----------
        path : path-like
            The existing file.
        spec : DatasetSpec
            The settings; they must equal the file's.
        compression : str, optional
            If given, must equal the file's.

        Raises
        ------
        DamperwatchError
            If the file is not a dataset, was written by another damperwatch
            version, holds other settings, or another compression was asked for.
        """
        path = Path(path)
        try:
            f = open_h5(path, "r+")
        except InputDataError as exc:
            raise _not_resumable(exc) from None
        try:
            try:
                check_format(f, path)
            except InputDataError as exc:
                raise _not_resumable(exc) from None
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
            killed = bool(f.attrs.get("writer_open", 0))
        except BaseException:
            f.close()
            raise
        if not killed:
            return cls(f, spec)
        f.close()
        kept = _recover(path, spec, stored_compression)
        writer = cls(open_h5(path, "r+"), spec)
        writer.recovered = kept
        return writer

    def missing(self) -> np.ndarray:
        """Indices of the records not yet done, ascending."""
        return np.flatnonzero(self._done[()] == 0)

    def write(self, index: int, chunk: bytes, labels: Sequence, crc: int | None = None) -> None:
        """Write one record's encoded chunk; its labels and done flag follow at a commit.

        Parameters
        ----------
        index : int
            Record index.
        chunk : bytes
            The chunk as stored (:func:`~damperwatch.datasets.schema.encode_chunk`).
        labels : sequence
            The label row, in :data:`~damperwatch.datasets.labels.LABEL_COLUMNS` order.
        crc : int, optional
            ``zlib.crc32(chunk)`` if already computed (by the worker).
        """
        self._acc.id.write_direct_chunk((int(index), 0, 0), chunk, filter_mask=0)
        if self._writeback is not None:
            # The chunk starts on its way to the disk now: a commit's fsync then waits
            # for the last few chunks only, not for everything since the last commit
            # (the final commit is in series with the whole run).  Advisory: the
            # commits' fsync is what makes records durable.
            self._writeback(self._fd, 0, 0, _SYNC_FILE_RANGE_WRITE)
        self._pending.append((int(index), tuple(labels),
                              zlib.crc32(chunk) if crc is None else int(crc)))
        if time.monotonic() - self._last_commit >= COMMIT_INTERVAL:
            self.commit()

    def commit(self) -> None:
        """Write the pending label rows, put everything on disk, then mark it done.

        Rows are written in runs of consecutive indices: one HDF5 call per run
        instead of one per record (a per-record call costs about 1 ms).
        """
        if self._pending:
            pending = sorted({i: (row, crc) for i, row, crc in self._pending}.items())
            index = np.array([i for i, _ in pending])
            rows = np.array([row for _, (row, _) in pending], dtype=self._dtype)
            crcs = np.array([crc for _, (_, crc) in pending], dtype="<u4")
            runs = np.flatnonzero(np.diff(index) != 1) + 1
            bounds = list(zip([0, *runs.tolist()], [*runs.tolist(), index.size]))
            for a, b in bounds:
                self._labels[index[a]:index[a] + b - a] = rows[a:b]
                self._crc[index[a]:index[a] + b - a] = crcs[a:b]
            self.file.flush()
            os.fsync(self._fd)  # chunks, labels, checksums on disk before the flags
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
        """Commit what is written, clear ``writer_open`` and close the file."""
        if self.file.id.valid:
            self.commit()
            self._mark_open(0)
            self.file.close()
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _recover(path: Path, spec: DatasetSpec, compression: str) -> int:
    """Copy the intact done records of a killed run's file into a fresh one, in place.

    Chunks are copied as stored bytes (no decompression) and kept only if
    their CRC-32 matches the one committed with them.  Returns the number kept.
    """
    fresh = path.with_name(f".{path.name}.recovering")
    fresh.unlink(missing_ok=True)
    kept = 0
    try:
        with h5py.File(path, "r") as old:
            done = old["done"][()] == 1
            crcs = old["chunk_crc32"][()]
            labels = old["labels"]
            acc = old["accelerations"]
            with contextlib.closing(DatasetWriter(_new_file(fresh, spec, compression),
                                                  spec)) as writer:
                for index in np.flatnonzero(done):
                    try:
                        mask, chunk = acc.id.read_direct_chunk((int(index), 0, 0))
                    except (OSError, KeyError, ValueError):
                        continue  # the index lost this chunk: regenerate it
                    if mask != 0 or zlib.crc32(chunk) != int(crcs[index]):
                        continue
                    writer.write(int(index), chunk, labels[int(index)].tolist(),
                                 int(crcs[index]))
                    kept += 1
                writer.commit()
        os.replace(fresh, path)
    except BaseException:
        fresh.unlink(missing_ok=True)
        raise
    return kept
