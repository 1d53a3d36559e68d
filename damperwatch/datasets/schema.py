"""The dataset file's schema: names, versions, the chunk encoding, opening checks.

Layout (``docs/datasets.md`` shows how to read it without damperwatch):

``/accelerations``  float32, shape (n_records, n_channels, max_samples) [m/s^2],
                    one chunk per record, shuffle + deflate (or none);
                    samples past a record's ``n_samples`` are NaN.
``/labels``         compound table, shape (n_records,), one field per label column
                    (:data:`~damperwatch.datasets.labels.LABEL_COLUMNS`).
``/done``           uint8, shape (n_records,): 1 once record i and its labels are
                    on disk.  Only rows with ``done == 1`` are valid.
``/chunk_crc32``    uint32, shape (n_records,): CRC-32 of each record's stored
                    (compressed) chunk bytes, to recover a killed run safely.
file attributes     ``format``, ``format_version``, ``damperwatch_version``, ``fs``,
                    ``channels``, ``units``, ``layout``, ``spec`` (JSON),
                    ``parameters`` (JSON), ``n_records``, ``max_samples``,
                    ``compression``, ``complete`` (1 only after every record is
                    done), ``writer_open`` (1 while a writer has the file open).
"""

from __future__ import annotations

import zlib
from pathlib import Path

import h5py
import numpy as np

from damperwatch.exceptions import DamperwatchError, InputDataError

__all__ = ["COMPRESSIONS", "FORMAT", "FORMAT_VERSION", "GZIP_LEVEL", "check_format",
           "early_dcpl", "encode_chunk", "open_h5"]

FORMAT = "damperwatch-dataset"
FORMAT_VERSION = 1
#: Chunk compressions: deflate after byte shuffle, or none.  Deflate is the
#: filter every HDF5 reader has (MATLAB, h5py, netCDF, R); LZF is not.
COMPRESSIONS = ("gzip", "none")
#: Deflate level recorded in the filter pipeline (decoding does not depend on it).
GZIP_LEVEL = 1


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
    if compression not in COMPRESSIONS:
        raise DamperwatchError(
            f"unknown compression {compression!r}; choose one of {list(COMPRESSIONS)}")
    chunk = np.full((acc.shape[0], max_samples), np.nan, dtype="<f4")
    chunk[:, :acc.shape[1]] = acc
    if compression == "none":
        return chunk.tobytes()
    shuffled = chunk.view(np.uint8).reshape(-1, 4).T.tobytes()  # HDF5 shuffle filter
    # Run-length matching only: 2.5x faster than level 1's LZ77 search for a chunk
    # 1 % larger (the mantissa bytes are noise; the gain is in the exponent bytes).
    # Still a standard zlib stream that HDF5's deflate filter decodes.
    encoder = zlib.compressobj(GZIP_LEVEL, zlib.DEFLATED, 15, 8, zlib.Z_RLE)
    return encoder.compress(shuffled) + encoder.flush()


def early_dcpl() -> h5py.h5p.PropDCID:
    """Dataset creation properties that allocate the whole dataset at creation."""
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
    return dcpl


def open_h5(path: Path, mode: str) -> h5py.File:
    """Open a file, turning HDF5's errors into messages that say what to do.

    Parameters
    ----------
    path : Path
        The HDF5 file.
    mode : str
        h5py mode ("r", "r+").
    """
    try:
        return h5py.File(path, mode)
    except FileNotFoundError:
        raise InputDataError(f"dataset file {str(path)!r} does not exist") from None
    except OSError as exc:
        raise _open_error(path, exc) from None


def _open_error(path: Path, exc: OSError) -> DamperwatchError:
    """The one-line error for an HDF5 file that would not open, told from HDF5's text."""
    text = str(exc)
    low = text.lower()
    where = repr(str(path))
    if isinstance(exc, PermissionError) or "errno = 13" in low or "permission denied" in low:
        return InputDataError(f"{where} cannot be opened: permission denied; check the file's "
                              "permissions (chmod) or copy it somewhere readable")
    # HDF5 says "unable to lock file" when another process holds it; "sblock" (the
    # superblock) in other messages must not be taken for a lock.
    if "unable to lock file" in low or "file locking" in low or "errno = 11" in low:
        return DamperwatchError(
            f"{where} is open for writing in another process (is a generation still "
            "running?); wait for it to finish")
    if "truncated file" in low:
        return InputDataError(
            f"{where} is truncated (shorter than HDF5 says it is): an incomplete copy or "
            "download; copy it again, or regenerate it with damperwatch generate --overwrite")
    if "signature" in low or "not an hdf5" in low:
        return InputDataError(f"{where} is not an HDF5 file")
    short = text if len(text) <= 160 else text[:160] + "..."
    return InputDataError(
        f"{where} cannot be opened as HDF5 ({short}); if a generation was killed while "
        "writing it, run the same generate command again or add --overwrite")


def check_format(f: h5py.File, path: Path) -> None:
    """Raise InputDataError unless ``f`` is a dataset file of this format version.

    Parameters
    ----------
    f : h5py.File
        The open file.
    path : Path
        Its path, for the message.
    """
    if f.attrs.get("format") != FORMAT:
        raise InputDataError(f"{str(path)!r} is not a damperwatch dataset (no format "
                             f"attribute {FORMAT!r})")
    version = int(f.attrs.get("format_version", -1))
    if version != FORMAT_VERSION:
        raise InputDataError(
            f"{str(path)!r} has dataset format version {version}; this damperwatch reads "
            f"version {FORMAT_VERSION}")
