"""The dataset file's schema: names, versions, the chunk encoding, opening checks.

Layout (``docs/datasets.md`` shows how to read it without damperwatch):

``/accelerations``  float32, shape (n_records, n_channels, max_samples) [m/s^2],
                    one chunk per record, byte shuffle + Blosc2/LZ4 (default; the
                    filter comes with ``hdf5plugin``), Blosc2/Zstd, shuffle +
                    deflate (every HDF5 reader has it) or none (:data:`CODECS`);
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

import os
import threading
import zlib
from pathlib import Path

import h5py
import numpy as np

from damperwatch.exceptions import DamperwatchError, InputDataError

__all__ = ["CODECS", "COMPRESSIONS", "DEFAULT_COMPRESSION", "DIRECT_BLOCKSIZE", "FORMAT",
           "FORMAT_VERSION", "GZIP_LEVEL", "check_filters", "check_format", "chunk_filters",
           "early_dcpl", "encode_chunk", "encode_chunk_into", "open_h5", "prepare_encoder"]

# hdf5plugin's Blosc2 filter takes its thread count from BLOSC_NTHREADS.  Unset, it
# starts new threads for every chunk (4 per chunk here, by strace), which a record's
# chunk (0.6 MB) does not repay and which leave a core idle while the workers, our
# parallelism, wait on them: one encode took 6.5 ms against 2.9 ms on one thread (100
# encodes), and the issue-11 run 1.56 s against 1.31 s with --jobs 2, 2.19 s against
# 2.13 s with --jobs 1 (benchmarks/bench_generate.py, one run, 2026-12-16).  A value
# the user set is kept.  The decoded values do not depend on it; the stored chunk
# records the thread count in one header byte.
os.environ.setdefault("BLOSC_NTHREADS", "1")

FORMAT = "damperwatch-dataset"
FORMAT_VERSION = 1
#: Deflate level recorded in the filter pipeline (decoding does not depend on it).
GZIP_LEVEL = 1
#: HDF5 filter id of Blosc2 (registered by ``import hdf5plugin``).
BLOSC2_FILTER_ID = 32026

#: Chunk compressions, name -> (Blosc2 compressor and level, or None; what it is for).
#: The mantissa bytes of the accelerations are noise: every codec keeps about half
#: of the raw float32 (the exponent bytes and the NaN padding compress), so the
#: fastest one is the default.  Deflate is the filter every HDF5 reader has
#: (MATLAB, h5py, netCDF, R); Blosc2 needs ``hdf5plugin`` (``import hdf5plugin``
#: before opening the file with h5py).
CODECS: dict[str, tuple[tuple[str, int] | None, str]] = {
    "blosc2-lz4": (("lz4", 5), "byte shuffle + Blosc2/LZ4: fastest (needs hdf5plugin)"),
    "blosc2-zstd": (("zstd", 1), "byte shuffle + Blosc2/Zstd level 1: ~4 % smaller, a "
                                 "little slower (needs hdf5plugin)"),
    "gzip": (None, "byte shuffle + deflate: readable everywhere (MATLAB), ~5x slower"),
    "none": (None, "no compression: twice the size"),
}
COMPRESSIONS = tuple(CODECS)
#: Compression of a new file unless asked otherwise.
DEFAULT_COMPRESSION = "blosc2-lz4"


def _check_compression(compression: str) -> None:
    if compression not in CODECS:
        raise DamperwatchError(
            f"unknown compression {compression!r}; choose one of {list(COMPRESSIONS)}")


def chunk_filters(compression: str) -> dict:
    """``h5py`` ``create_dataset`` keywords of a compression's filter pipeline.

    Parameters
    ----------
    compression : str
        One of :data:`COMPRESSIONS`.
    """
    _check_compression(compression)
    if compression == "gzip":
        return {"compression": "gzip", "compression_opts": GZIP_LEVEL, "shuffle": True}
    blosc = CODECS[compression][0]
    if blosc is None:
        return {}
    try:
        import hdf5plugin
    except ImportError:
        raise DamperwatchError(
            f"compression {compression!r} needs hdf5plugin: pip install hdf5plugin, or "
            "use --compression gzip") from None
    cname, level = blosc
    return dict(hdf5plugin.Blosc2(cname=cname, clevel=level,
                                  filters=hdf5plugin.Blosc2.SHUFFLE))


#: Per process: (pid, in-memory file, dataset) of each (compression, chunk shape), to
#: run HDF5's own filter pipeline on one chunk (see :func:`encode_chunk`).
_SCRATCH: dict[tuple, tuple[int, h5py.File, h5py.Dataset, np.ndarray]] = {}


def _scratch(compression: str, shape: tuple[int, int]) -> tuple[h5py.Dataset, np.ndarray]:
    key = (compression, shape)
    entry = _SCRATCH.get(key)
    if entry is None or entry[0] != os.getpid():  # a forked worker makes its own
        f = h5py.File(f"damperwatch-scratch-{os.getpid()}-{compression}-{shape}", "w",
                      driver="core", backing_store=False)
        dset = f.create_dataset("chunk", (1, *shape), dtype="<f4", chunks=(1, *shape),
                                fillvalue=np.nan, **chunk_filters(compression))
        entry = (os.getpid(), f, dset, np.full((1, *shape), np.nan, dtype="<f4"))
        _SCRATCH[key] = entry
    return entry[2], entry[3]


def _filter_pipeline_chunk(acc: np.ndarray, max_samples: int, compression: str) -> bytes:
    """The chunk through HDF5's filter pipeline on an in-memory dataset (the reference)."""
    n_channels, n = acc.shape
    dset, buffer = _scratch(compression, (n_channels, max_samples))
    buffer[0, :, :n] = acc
    buffer[0, :, n:] = np.nan
    dset.write_direct(buffer)
    mask, chunk = dset.id.read_direct_chunk((0, 0, 0))
    if mask != 0:
        raise DamperwatchError(f"the {compression} filter skipped a chunk (mask {mask})")
    return bytes(chunk)


#: Serialises the direct filter calls of this process (see :meth:`_DirectFilter.__call__`).
_FILTER_LOCK = threading.Lock()


def _read_back(chunk: bytes, shape: tuple[int, int], compression: str) -> np.ndarray:
    """What HDF5's filter pipeline decodes ``chunk`` to: float32, shape ``shape``."""
    dset, _ = _scratch(compression, shape)
    dset.id.write_direct_chunk((0, 0, 0), chunk, filter_mask=0)
    return dset[0]


#: Blosc2 block size [bytes] of the chunks the direct filter writes (see _DirectFilter):
#: of 256 kB (Blosc2's own choice for a plain chunk), 512 kB and 1 MB, 1 MB takes the
#: fewest instructions and stores the smallest chunks (1.5 % above the B2ND frames).
DIRECT_BLOCKSIZE = 1024 * 1024


class _DirectFilter:
    """hdf5plugin's Blosc2 filter function, called on a chunk without HDF5 around it.

    Through HDF5 (write to an in-memory dataset, read the stored chunk back) a
    chunk costs about twice what the filter itself takes: the core driver
    allocates file space for every rewritten chunk and the bytes are copied
    three times.  The filter is a plain C function,
    ``blosc2_filter_function(flags, cd_nelmts, cd_values, nbytes, &buf_size, &buf)``,
    exported by the plugin library.  Called with the first seven ``cd_values``
    HDF5 stored for the dataset (after the filter's own ``set_local``: no chunk
    rank and shape) and a block size of :data:`DIRECT_BLOCKSIZE`, it writes a
    plain Blosc2 super-chunk instead of the B2ND frame HDF5's pipeline writes:
    the same compressor and shuffle, without B2ND's two extra copies of the
    chunk and its zero fill (about 2.6 of the 10 million instructions the
    filter takes per record of the issue-11 run, callgrind).  The filter's
    decoder tells the two forms apart by their content, so every reader of the
    filter decodes both.  :meth:`load` checks on a test chunk that HDF5's
    pipeline decodes the direct chunk to exactly the float32 values encoded,
    and returns None (use the pipeline) if anything differs or is missing.
    """

    def __init__(self, function, libc, flags: int, cd_values: tuple[int, ...],
                 shape: tuple[int, int]) -> None:
        import ctypes

        self._ctypes = ctypes
        self.function, self.libc, self.flags, self.shape = function, libc, flags, shape
        self.cd_values = (ctypes.c_uint * len(cd_values))(*cd_values)
        self.n_values = len(cd_values)
        self.nbytes = 4 * shape[0] * shape[1]

    @classmethod
    def load(cls, compression: str, shape: tuple[int, int]) -> _DirectFilter | None:
        """The direct filter for a compression and chunk shape, or None if unavailable."""
        import ctypes
        import sys

        try:
            import hdf5plugin

            name = {"win32": "h5blosc2.dll", "darwin": "libh5blosc2.dylib"}.get(
                sys.platform, "libh5blosc2.so")
            lib = ctypes.CDLL(os.path.join(hdf5plugin.PLUGIN_PATH, name))
            function = lib.blosc2_filter_function
            libc = ctypes.CDLL(None) if sys.platform != "win32" else None
            if libc is None:
                return None  # the filter frees with the C runtime's free: not ours to pick
            libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
            libc.free.restype, libc.free.argtypes = None, [ctypes.c_void_p]
        except (ImportError, OSError, AttributeError):
            return None
        function.restype = ctypes.c_size_t
        function.argtypes = [ctypes.c_uint, ctypes.c_size_t, ctypes.POINTER(ctypes.c_uint),
                             ctypes.c_size_t, ctypes.POINTER(ctypes.c_size_t),
                             ctypes.POINTER(ctypes.c_void_p)]
        dset, _ = _scratch(compression, shape)
        code, flags, values, _ = dset.id.get_create_plist().get_filter(0)
        if code != BLOSC2_FILTER_ID or len(values) < 7:
            return None
        # Values 0-6: filter revision, block size, type size, chunk bytes, level,
        # shuffle, compressor.  Without the chunk rank (value 7 on) the filter
        # writes a plain Blosc2 super-chunk.
        plain = (values[0], DIRECT_BLOCKSIZE, *values[2:7])
        direct = cls(function, libc, flags, plain, shape)
        # HDF5's pipeline must decode it to the very float32 values, padding included,
        # on a chunk like a record; a few thousand values are enough to tell.
        rng = np.random.default_rng(0)
        test = rng.standard_normal((shape[0], max(1, min(shape[1] * 2 // 3, 4096))))
        expected = np.full(shape, np.nan, dtype="<f4")
        expected[:, :test.shape[1]] = test
        try:
            same = _read_back(direct(test), shape, compression).tobytes() == \
                expected.tobytes()
        except (DamperwatchError, OSError, ValueError):
            return None
        finally:  # the in-memory file is not needed any more (nor inherited by a fork)
            _SCRATCH.pop((compression, shape))[1].close()
        return direct if same else None

    def __call__(self, acc: np.ndarray, into=None) -> bytes | int:
        """Encode accelerations ``(n_channels, n)``, ``n <= shape[1]``, NaN-padded.

        Returns the chunk's bytes; or, given a writable buffer ``into`` the chunk
        fits in, copies it there (one copy instead of two: no bytes object) and
        returns its size.
        """
        ctypes = self._ctypes
        address = self.libc.malloc(self.nbytes)  # the filter frees it and returns its own
        if not address:
            raise MemoryError("no memory for a chunk buffer")
        n = acc.shape[1]
        view = np.ctypeslib.as_array((ctypes.c_float * (self.nbytes // 4)).from_address(address))
        view = view.reshape(self.shape)
        view[:, :n] = acc  # float32, rounded to nearest like h5py's conversion
        view[:, n:] = np.nan
        buffer = ctypes.c_void_p(address)
        size = ctypes.c_size_t(self.nbytes)
        # One call at a time, as HDF5 itself would run the filter (its global lock, and
        # h5py's): Dask workers run tasks in threads, and Blosc2's library state is global.
        with _FILTER_LOCK:
            out = self.function(self.flags, self.n_values, self.cd_values, self.nbytes,
                                ctypes.byref(size), ctypes.byref(buffer))
        try:
            if out == 0:
                raise DamperwatchError("the Blosc2 filter failed on a chunk")
            if into is not None and out <= len(into):
                target = (ctypes.c_char * out).from_buffer(into)
                ctypes.memmove(target, buffer.value, out)
                del target  # no export of ``into`` left behind
                return out
            return ctypes.string_at(buffer.value, out)
        finally:
            self.libc.free(buffer.value)  # ours on failure, the filter's output otherwise


#: The direct filter of each (compression, chunk shape), None if unusable.  Only
#: function pointers and filter values: a forked worker uses its parent's.
_DIRECT: dict[tuple, _DirectFilter | None] = {}


_LOAD_LOCK = threading.Lock()


def _direct_filter(compression: str, shape: tuple[int, int]) -> _DirectFilter | None:
    key = (compression, shape)
    if key not in _DIRECT:
        with _LOAD_LOCK:  # threads of one process load it once
            if key not in _DIRECT:
                _DIRECT[key] = _DirectFilter.load(compression, shape)
    return _DIRECT[key]


def prepare_encoder(compression: str, shape: tuple[int, int]) -> None:
    """Load what :func:`encode_chunk` needs for a compression, once, in this process.

    Called before local workers are forked, so that they inherit the loaded
    filter instead of each importing ``hdf5plugin`` and checking the filter
    (about 0.1 s of CPU per worker).

    Parameters
    ----------
    compression : str
        One of :data:`COMPRESSIONS`.
    shape : (int, int)
        Chunk shape ``(n_channels, max_samples)``.
    """
    _check_compression(compression)
    if CODECS[compression][0] is not None:
        _direct_filter(compression, shape)


def encode_chunk(acc: np.ndarray, max_samples: int, compression: str) -> bytes:
    """One record's chunk as the bytes HDF5 stores (compressed in the worker).

    Parameters
    ----------
    acc : ndarray, shape (n_channels, n_samples)
        Accelerations [m/s^2]; cast to float32 and padded with NaN to ``max_samples``.
    max_samples : int
        Chunk length along time.
    compression : str
        One of :data:`COMPRESSIONS`.

    Returns
    -------
    bytes
        The chunk as HDF5 stores it, so the parent can write it with
        ``write_direct_chunk`` without recompressing.  Blosc2 chunks come from
        the filter itself: its C function called directly (:class:`_DirectFilter`:
        a plain Blosc2 super-chunk, checked once per process to decode through
        HDF5's pipeline to the very values encoded), or else HDF5's pipeline on an
        in-memory dataset of the same layout (a B2ND frame: other bytes, the same
        float32 values); deflate is done here with zlib (run-length matching,
        see below).
    """
    _check_compression(compression)
    n_channels, n = acc.shape
    if CODECS[compression][0] is not None:
        direct = _direct_filter(compression, (n_channels, max_samples))
        if direct is not None:
            return direct(acc)
        return _filter_pipeline_chunk(acc, max_samples, compression)
    chunk = np.full((n_channels, max_samples), np.nan, dtype="<f4")
    chunk[:, :n] = acc
    if compression == "none":
        return chunk.tobytes()
    shuffled = chunk.view(np.uint8).reshape(-1, 4).T.tobytes()  # HDF5 shuffle filter
    # Run-length matching only: 2.5x faster than level 1's LZ77 search for a chunk
    # 1 % larger (the mantissa bytes are noise; the gain is in the exponent bytes).
    # Still a standard zlib stream that HDF5's deflate filter decodes.
    encoder = zlib.compressobj(GZIP_LEVEL, zlib.DEFLATED, 15, 8, zlib.Z_RLE)
    return encoder.compress(shuffled) + encoder.flush()


def encode_chunk_into(acc: np.ndarray, max_samples: int, compression: str,
                      into: memoryview) -> int | bytes:
    """:func:`encode_chunk`, written into a buffer (a worker's shared slot).

    Parameters
    ----------
    acc, max_samples, compression
        As in :func:`encode_chunk`.
    into : writable buffer (e.g. a memoryview of shared memory)
        Where the chunk goes if it fits.

    Returns
    -------
    int or bytes
        The chunk's size in bytes, written at the start of ``into``; or the
        chunk itself if it does not fit there.  The same bytes as
        :func:`encode_chunk`; a Blosc2 chunk goes from the filter's output
        straight into ``into``.
    """
    _check_compression(compression)
    if CODECS[compression][0] is not None:
        direct = _direct_filter(compression, (acc.shape[0], max_samples))
        if direct is not None:
            return direct(acc, into)
    chunk = encode_chunk(acc, max_samples, compression)
    if len(chunk) > len(into):
        return chunk
    into[:len(chunk)] = chunk
    return len(chunk)


def check_filters(dataset: h5py.Dataset, path: Path) -> None:
    """Raise InputDataError, in one line, if this h5py cannot decode ``dataset``.

    Parameters
    ----------
    dataset : h5py.Dataset
        The accelerations of an open file.
    path : Path
        The file, for the message.
    """
    dcpl = dataset.id.get_create_plist()
    for k in range(dcpl.get_nfilters()):
        code = dcpl.get_filter(k)[0]
        if not h5py.h5z.filter_avail(code):
            name = "Blosc2" if code == BLOSC2_FILTER_ID else f"HDF5 filter {code}"
            raise InputDataError(
                f"{str(path)!r} is compressed with {name} (filter id {code}), which this "
                "h5py cannot decode: pip install hdf5plugin (then `import hdf5plugin` "
                "before h5py.File in your own code), or regenerate it with "
                "--compression gzip")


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
        import hdf5plugin  # noqa: F401  (registers the Blosc2 filter, if installed)
    except ImportError:
        pass  # check_filters says what is missing when a file needs it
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
