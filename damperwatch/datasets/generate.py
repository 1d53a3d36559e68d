"""Generate a dataset: any record on its own, or all of them in parallel into HDF5.

Work split: worker processes simulate a batch of records each and compress
their chunks; the calling process is the only one that writes the file
(:class:`~damperwatch.datasets.writer.DatasetWriter`), so HDF5 needs no locking.
At most a few tasks per worker are in flight, which bounds the results waiting
to be written: memory stays flat whatever the number of records.

Workers.  On Linux the local workers are forked from this process before the
output file is opened: they start in milliseconds with every module already
imported, where a fresh interpreter (joblib's loky) spends about a second of
CPU per worker importing numpy, scipy and h5py -- as long as the whole
450-record benchmark run takes once the records are fast.  Elsewhere, with
``backend="loky"``, or with ``backend="dask"`` the tasks go through joblib.
A record depends on ``(spec.seed, index)`` only, so every backend and number
of workers writes the same file.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import sys
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from damperwatch.atomic import check_writable
from damperwatch.datasets.labels import LABEL_COLUMNS, noise_rng, record_draws
from damperwatch.datasets.schema import (
    COMPRESSIONS,
    DEFAULT_COMPRESSION,
    encode_chunk,
    encode_chunk_into,
    prepare_encoder,
)
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.datasets.writer import DatasetWriter
from damperwatch.exceptions import DamperwatchError, ParameterError, SamplingRateError
from damperwatch.records import Record
from damperwatch.simulators.dofs import POINTS
from damperwatch.simulators.parameters import DamperState
from damperwatch.simulators.simulate import MIN_SAMPLES_PER_WAVE, lead_in_time, simulate
from damperwatch.simulators.track import synthesise

__all__ = ["check_feasible", "fill", "generate", "keep_large_arrays_mapped", "record_for",
           "sensor_noise_std"]

#: Tasks per worker in flight (forked workers) or in one submission window (joblib):
#: enough that the wait for a window's last task costs about 3 %.
TASKS_PER_WORKER = 16
#: Largest number of records per joblib task (a task then takes ~0.1 s).
MAX_BATCH = 4
#: Most records computed but not yet written (about 200 MB of 2 km records):
#: with many Dask workers the single writer is the bottleneck, and this bound
#: keeps memory flat instead of letting results pile up.
MAX_IN_FLIGHT = 512


def record_for(spec: DatasetSpec, index: int) -> Record:
    """Simulate record ``index`` of a dataset, from ``(spec.seed, index)`` alone.

    Parameters
    ----------
    spec : DatasetSpec
    index : int
        Record index, ``0 <= index < spec.n_records``.

    Returns
    -------
    Record
        Accelerations [m/s^2] at ``spec.channels``, shape (n_channels, n_samples),
        float64 (the file stores them as float32), sensor noise included;
        ``metadata["labels"]`` is the record's label row.
    """
    draws = record_draws(spec, index)
    labels = dict(draws["labels"])
    profile = synthesise(draws["track"], draws["track_seed"])
    # Simulated at the true speed; the record carries the logged one (label speed_kmh).
    v_true = labels["true_speed_kmh"]
    if spec.speed_ramp:
        from damperwatch.simulators.variable_speed import SpeedProfile, simulate_varying_speed

        ramp = SpeedProfile.ramp(v_true, v_true + spec.speed_ramp, spec.length)
        record = simulate_varying_speed(ramp, draws["damper"], draws["params"], profile,
                                        fs=spec.fs)
    else:
        record = simulate(v_true, draws["damper"], draws["params"], profile, fs=spec.fs)
    acc = record.accelerations
    if spec.noise_abs > 0 or spec.noise_rel > 0:
        # Drawn for all five points, so the noise of a point does not depend on `channels`.
        acc = acc + sensor_noise_std(spec, record)[:, None] * noise_rng(
            spec, index).standard_normal(acc.shape)
    rows = [POINTS.index(c) for c in spec.channels]
    acc = acc if rows == list(range(len(POINTS))) else acc[rows]  # no copy for all five
    labels["n_samples"] = record.n_samples
    labels["analysis_start"] = record.analysis_start
    labels = {name: labels[name] for name in LABEL_COLUMNS}
    metadata = dict(record.metadata)
    metadata.update(failed=labels["failed"], labels=labels, dataset_index=int(index),
                    dataset_seed=spec.seed)
    trace = record.speed_trace
    if trace is not None:  # the logged trace carries the record's logged-speed error
        trace = trace * (labels["speed_kmh"] / v_true)
    return Record(acc, record.fs, spec.channels, None if trace is not None
                  else labels["speed_kmh"], record.analysis_start, metadata, trace)


def sensor_noise_std(spec: DatasetSpec, record: Record) -> np.ndarray:
    """Standard deviation of a record's white sensor noise under ``spec``, per channel.

    Parameters
    ----------
    spec : DatasetSpec
        ``noise_abs`` [m/s^2] and ``noise_rel`` (fraction of each channel's RMS).
    record : Record
        The noise-free record; its RMS is taken over the analysed part.

    Returns
    -------
    ndarray, shape (n_channels,)
        ``sqrt(noise_abs^2 + (noise_rel * rms)^2)`` [m/s^2].
    """
    rms = np.sqrt(np.mean(record.analysed() ** 2, axis=1))
    return np.sqrt(spec.noise_abs**2 + (spec.noise_rel * rms) ** 2)


def check_feasible(spec: DatasetSpec) -> None:
    """Fail fast, before any file is touched, if some record cannot be simulated.

    Checks the sampling rate against the highest speed and the track length
    against the lead-in at the lowest speed, for every damper state.

    Parameters
    ----------
    spec : DatasetSpec
        The settings to check.

    Raises
    ------
    SamplingRateError, ParameterError
    """
    f_max = spec.max_speed_kmh / 3.6 / spec.wavelength_min
    if spec.fs < MIN_SAMPLES_PER_WAVE * f_max:
        raise SamplingRateError(
            f"sampling rate {spec.fs:g} Hz does not resolve the track excitation up to "
            f"{f_max:.2f} Hz at {spec.max_speed_kmh:g} km/h; use fs >= "
            f"{math.ceil(MIN_SAMPLES_PER_WAVE * f_max)} Hz")
    speed = spec.min_speed_kmh
    track = spec.track_settings(spec.sigma[0] if isinstance(spec.sigma, tuple)
                                else spec.sigma.low, 0.0, spec.synthesis[0])
    duration = spec.length / (speed / 3.6)
    for state in spec.states:
        damper = DamperState({c: state.level for c in state.corners})
        start = lead_in_time(speed, spec.params, damper, track)
        if start >= 0.8 * duration:
            raise ParameterError(
                f"track length {spec.length:g} m is too short at {speed:g} km/h: the lead-in "
                f"alone takes {start * speed / 3.6:.0f} m (damper state {state.failed} at "
                f"{state.level:g}); use a length of {math.ceil(start * speed / 3.6 * 1.5)} m or "
                "more (--length)")


def _compute_batch(spec: DatasetSpec, indices: list[int], compression: str,
                   slots: list[int] | None = None
                   ) -> tuple[list[tuple[int, bytes, tuple, int]], dict[str, float]]:
    """Worker task: simulate and encode some records.

    Returns ``([(index, chunk, label tuple, crc32), ...], timings)`` with the
    seconds spent simulating and compressing.  The chunk is its bytes; with
    ``slots`` (a forked worker's shared slots, one per record) it is encoded
    straight into its slot and given as ``(slot, size)`` (bytes if it does not fit).
    """
    out, t_sim, t_enc = [], 0.0, 0.0
    for k, index in enumerate(indices):
        t0 = time.perf_counter()
        record = record_for(spec, int(index))
        t1 = time.perf_counter()
        if slots is None:
            chunk = encode_chunk(record.accelerations, spec.max_samples, compression)
            crc = zlib.crc32(chunk)
        else:
            view = _SLOTS.view(slots[k], _SLOTS.slot_bytes)
            chunk = encode_chunk_into(record.accelerations, spec.max_samples, compression, view)
            if isinstance(chunk, int):
                crc = zlib.crc32(view[:chunk])
                chunk = (slots[k], chunk)
            else:
                crc = zlib.crc32(chunk)
            view.release()
        t_sim += t1 - t0
        t_enc += time.perf_counter() - t1
        labels = record.metadata["labels"]
        out.append((int(index), chunk, tuple(labels[name] for name in LABEL_COLUMNS), crc))
    return out, {"simulate": t_sim, "encode": t_enc, "records": len(indices)}


def _check_jobs(n_jobs) -> None:
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or n_jobs == 0:
        raise ParameterError(f"n_jobs must be a non-zero integer (-1 = all cores), got {n_jobs!r}")


def _check_backend(backend: str | None) -> None:
    if backend not in (None, "loky", "dask"):
        raise ParameterError(f"unknown backend {backend!r}; choose None, 'loky' or 'dask'")
    if backend == "dask":
        try:
            from distributed import get_client

            get_client()
        except (ImportError, ValueError):
            raise DamperwatchError(
                "backend='dask' needs dask.distributed and a running Client: "
                "pip install 'damperwatch[distributed]', then "
                "client = distributed.Client('scheduler-address:8786') before generating"
            ) from None


def _batches(indices: np.ndarray, size: int) -> list[list[int]]:
    return [indices[k:k + size].tolist() for k in range(0, indices.size, size)]


def _window(workers: int, batch: int) -> int:
    """Tasks per submission window: a few per worker, at most MAX_IN_FLIGHT records."""
    return max(workers, min(TASKS_PER_WORKER * workers, MAX_IN_FLIGHT // batch))


def _fork_available() -> bool:
    """Whether local workers are forked (Linux), rather than started by loky."""
    import multiprocessing

    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


def keep_large_arrays_mapped() -> None:
    """Let glibc keep freed record-sized arrays instead of unmapping them (Linux).

    By default glibc returns every freed block above 128 kB (until its adaptive
    threshold grows) to the system, and the next record's arrays fault their
    pages in again: about 60 000 page faults for 150 records, 10-15 % of the
    CPU time of a cold worker.  With a 256 MB mmap threshold and a 512 MB trim
    threshold the pages are reused.  Called by each forked worker and by the
    ``generate`` command (processes of ours); library callers keep the defaults.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.mallopt(-3, 256 << 20)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 512 << 20)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        pass


def _forked_worker_init() -> None:
    """In each forked worker: leave Ctrl-C to the parent, die with it, reuse pages."""
    keep_large_arrays_mapped()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the pool and reports
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG: a killed parent kills us
    except (OSError, AttributeError):
        pass


#: Tasks per forked worker in flight: enough to keep it busy while the parent writes.
FORKED_TASKS_PER_WORKER = 4
#: The shared buffer of the forked pool (set before forking, so workers inherit it).
_SLOTS: _SlotBuffer | None = None
#: The spec the forked pool was made for (inherited by its workers like ``_SLOTS``).
_POOL_SPEC: DatasetSpec | None = None


class _SlotBuffer:
    """Shared memory through which forked workers hand their chunks to the writer.

    A chunk (about 0.6 MB) pickled through a pipe is copied four times and
    costs the parent as much CPU as writing it; a worker instead copies it into
    a slot of this anonymous shared mapping and returns the slot number, and the
    parent writes straight from it.  Slots are assigned to a task when it is
    submitted and freed once its records are written.
    """

    def __init__(self, n_slots: int, slot_bytes: int) -> None:
        import mmap

        self.slot_bytes = slot_bytes
        self.memory = mmap.mmap(-1, n_slots * slot_bytes)  # MAP_SHARED | MAP_ANONYMOUS
        self.free = list(range(n_slots))

    def view(self, slot: int, size: int) -> memoryview:
        start = slot * self.slot_bytes
        return memoryview(self.memory)[start:start + size]


def _into_slots(task: Callable, spec: DatasetSpec | None, indices: list[int], compression: str,
                slots: list[int]) -> tuple[list, dict]:
    """Worker side: run the task, move each chunk into its slot (bytes if it does not fit).

    ``spec`` None: the pool's spec, inherited with the fork (not pickled with every task).
    """
    if spec is None:
        spec = _POOL_SPEC
    if task is _compute_batch:  # encodes into the slots itself: one copy less
        return _compute_batch(spec, indices, compression, slots)
    results, timings = task(spec, indices, compression)
    out = []
    for (index, chunk, labels, crc), slot in zip(results, slots):
        if len(chunk) <= _SLOTS.slot_bytes:
            start = slot * _SLOTS.slot_bytes
            _SLOTS.memory[start:start + len(chunk)] = chunk
            chunk = (slot, len(chunk))
        out.append((index, chunk, labels, crc))
    return out, timings


def _prepare_fork(spec: DatasetSpec, compression: str) -> None:
    """Load, before forking, what every worker would otherwise load for itself.

    numpy's lazily imported ``fft`` and ``ctypeslib``, the BLAS thread
    controller of the simulator and the chunk encoder (``hdf5plugin`` and its
    Blosc2 filter): about 0.15 s of CPU per worker.
    """
    import numpy.ctypeslib
    import numpy.fft  # noqa: F401

    from damperwatch.simulators.simulate import _blas_controller

    _blas_controller()
    prepare_encoder(compression, (len(spec.channels), spec.max_samples))


class _ForkedPool:
    """Worker processes forked from this one, all started at construction.

    Parameters
    ----------
    workers : int
        Number of processes.
    spec : DatasetSpec
        Sizes the shared slots (one raw chunk each, the most a codec can need).
    batch : int
        Most records per task.
    """

    def __init__(self, workers: int, spec: DatasetSpec, batch: int) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        global _SLOTS, _POOL_SPEC
        self.workers = workers
        self.in_flight = FORKED_TASKS_PER_WORKER * workers
        self.batch = batch
        self.spec = spec
        self._stopping = None  # the thread of stop(), once called
        _SLOTS = self.slots = _SlotBuffer(
            self.in_flight * batch, 4 * len(spec.channels) * spec.max_samples + 65536)
        _POOL_SPEC = spec
        self.executor = ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context("fork"),
            initializer=_forked_worker_init)
        # Every object that exists now moves to the collector's permanent generation
        # before the fork: the workers' collections then never walk (and so never
        # copy-on-write) the inherited heap, and the parent's are cheaper too.  Undone
        # by shutdown().
        gc.freeze()
        self._froze = True
        try:
            self.executor.submit(int).result()  # with fork, the first submit starts every worker
        except BaseException:
            self.shutdown()
            raise

    def results(self, task: Callable, spec: DatasetSpec, batches: list[list[int]],
                compression: str) -> Iterator[tuple[list, dict]]:
        """Results as they finish, ``in_flight`` tasks submitted (a sliding window).

        The first ``in_flight`` tasks are submitted now, before the first result
        is asked for: the workers start while the caller opens the file.  Chunks
        come as memoryviews of the shared slots, valid until the next result.
        """
        if max(len(b) for b in batches) > self.batch:
            raise ParameterError(f"batches of more than {self.batch} records for this pool")
        todo = iter(batches)
        pending: dict = {}

        def submit() -> None:
            batch = next(todo, None)
            if batch is not None:
                slots = [self.slots.free.pop() for _ in batch]
                # The workers have the pool's spec already: ~2 kB less to pickle a task.
                future = self.executor.submit(_into_slots, task,
                                              None if spec is self.spec else spec, batch,
                                              compression, slots)
                pending[future] = slots

        for _ in range(self.in_flight):
            submit()
        return self._drain(pending, submit)

    def _drain(self, pending: dict, submit: Callable) -> Iterator[tuple[list, dict]]:
        """The results of ``pending`` as they finish, ``submit`` refilling the window."""
        from concurrent.futures import FIRST_COMPLETED, wait

        try:
            while pending:
                done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                for future in done:
                    results, timings = future.result()
                    views = [self.slots.view(*chunk) if isinstance(chunk, tuple) else None
                             for _, chunk, _, _ in results]
                    try:
                        yield ([(i, v if v is not None else c, lab, crc)
                                for (i, c, lab, crc), v in zip(results, views)], timings)
                    finally:  # the views must not outlive the mapping
                        for v in views:
                            if v is not None:
                                v.release()
                    self.slots.free.extend(pending.pop(future))
                    submit()
        finally:
            for future in pending:
                future.cancel()

    def stop(self) -> None:
        """Let the workers exit in the background (every result is in): no waiting here.

        The parent finishes the file meanwhile (its last commit waits for the
        disk) instead of first waiting for the workers to exit (about 25 ms).
        """
        import threading

        if self._stopping is None:
            self._stopping = threading.Thread(
                target=self.executor.shutdown, kwargs={"wait": True, "cancel_futures": True},
                name="damperwatch-pool-stop", daemon=True)
            self._stopping.start()

    def shutdown(self) -> None:
        """Stop the workers (after their current task) and free the shared slots."""
        global _SLOTS, _POOL_SPEC
        if self._stopping is not None:
            self._stopping.join()
        self.executor.shutdown(wait=True, cancel_futures=True)
        self.slots.memory.close()
        _SLOTS = _POOL_SPEC = None
        if self._froze:
            gc.unfreeze()
            self._froze = False


def _results(spec: DatasetSpec, batches: list[list[int]], compression: str, n_jobs: int,
             backend: str | None, task: Callable | None = None, pool=None
             ) -> Iterable[tuple[list, dict]]:
    """Yield task results as they finish, with a bounded number of tasks in flight.

    ``task(spec, indices, compression)`` defaults to :func:`_compute_batch`
    (the benchmark substitutes a stand-in to measure the storage pipeline alone).
    ``pool`` is a started :class:`_ForkedPool`, if any.
    """
    task = task or _compute_batch
    if backend is None and n_jobs == 1:
        for batch in batches:
            yield task(spec, batch, compression)
        return
    batch_max = max(len(b) for b in batches)
    if pool is not None:
        yield from pool.results(task, spec, batches, compression)
        return
    import joblib

    with joblib.parallel_config(backend=backend or "loky", n_jobs=n_jobs):
        workers = joblib.effective_n_jobs(n_jobs)
        window = _window(workers, batch_max)
        with joblib.Parallel(return_as="generator_unordered", pre_dispatch="all") as parallel:
            delayed = joblib.delayed(task)
            for k in range(0, len(batches), window):
                yield from parallel(delayed(spec, b, compression) for b in batches[k:k + window])


def _workers(n_jobs: int) -> int:
    return n_jobs if n_jobs > 0 else max(1, (os.cpu_count() or 1) + 1 + n_jobs)


class _NoBar:
    """What ``_fill`` needs of a tqdm bar, doing nothing."""

    def __enter__(self) -> _NoBar:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def update(self, n: int = 1) -> None:
        pass


def _progress_bar(total: int, progress: bool | None, desc: str):
    # No bar (off, or None off a terminal, as tqdm decides it): tqdm is not even imported
    # (about 30 ms of the start-up of a short run).
    isatty = getattr(sys.stderr, "isatty", None)
    if progress is False or (progress is None and not (isatty and isatty())):
        return _NoBar()
    from tqdm.auto import tqdm

    disable = None if progress is None else not progress
    return tqdm(total=total, disable=disable, unit="rec", desc=desc, file=sys.stderr,
                dynamic_ncols=True)


def generate(
    spec: DatasetSpec,
    path: str | os.PathLike,
    n_jobs: int = 1,
    overwrite: bool = False,
    progress: bool | None = None,
    backend: str | None = None,
    compression: str | None = None,
    batch_size: int | None = None,
) -> Path:
    """Generate every record of ``spec`` into an HDF5 file, resuming if it exists.

    Parameters
    ----------
    spec : DatasetSpec
    path : path-like
        Output ``.h5`` file.  If it exists and holds the same settings, only its
        missing records are generated (resume); other settings are an error.
    n_jobs : int
        Worker processes (joblib; -1 = all cores, 1 = in this process).
    overwrite : bool
        Start over, replacing an existing file.
    progress : bool or None
        Show a tqdm progress bar; None (default) shows it on a terminal only.
    backend : {None, "loky", "dask"}
        None: local workers, forked on Linux (see the module docstring), loky
        elsewhere; ``"loky"``: joblib's loky processes; ``"dask"`` runs the
        workers on the current ``dask.distributed`` Client's cluster
        (``pip install 'damperwatch[distributed]'``).  All give the same file.
    compression : str, optional
        Chunk compression of a new file, one of
        :data:`~damperwatch.datasets.schema.COMPRESSIONS` (default
        ``"blosc2-lz4"``: byte shuffle + Blosc2/LZ4 through ``hdf5plugin``;
        ``"gzip"`` for readers without the plugin, e.g. MATLAB); on resume, the
        file's own (asking for another is an error).
    batch_size : int, optional
        Records per joblib task (default: up to 8, fewer for small datasets).

    Returns
    -------
    pathlib.Path
        The file, complete.

    Raises
    ------
    DamperwatchError
        Bad settings, an unwritable path, an existing file with other settings.
    """
    if not isinstance(spec, DatasetSpec):
        raise ParameterError(f"spec must be a DatasetSpec, got {type(spec).__name__}")
    _check_jobs(n_jobs)
    _check_backend(backend)
    if compression is not None and compression not in COMPRESSIONS:
        raise ParameterError(
            f"unknown compression {compression!r}; choose one of {list(COMPRESSIONS)}")
    if batch_size is not None and (not isinstance(batch_size, int) or batch_size < 1):
        raise ParameterError(f"batch_size must be a positive integer, got {batch_size!r}")
    check_feasible(spec)
    path = check_writable(path, overwrite=True)
    if path.exists() and overwrite:
        path.unlink()
    pool = started = None
    if backend is None and _workers(n_jobs) > 1 and _fork_available():
        # Before the file is open: no worker inherits it.
        _prepare_fork(spec, compression or DEFAULT_COMPRESSION)
        pool = _ForkedPool(_workers(n_jobs), spec, batch_size or MAX_BATCH)
    try:
        if path.exists():
            writer = DatasetWriter.resume(path, spec, compression)
        else:
            if pool is not None:
                # A new file needs every record: the workers start on the first ones
                # while this process creates the file (about 20 ms).
                everything = np.arange(spec.n_records)
                started = pool.results(_compute_batch, spec, _batches(
                    everything, _batch_size(everything.size, n_jobs, batch_size)),
                    compression or DEFAULT_COMPRESSION)
            writer = DatasetWriter.create(path, spec, compression or DEFAULT_COMPRESSION)
        with writer:
            _fill(writer, n_jobs, backend, progress, batch_size, None, pool, started)
            if pool is not None:
                pool.stop()  # the workers exit while the file is finished
            if not writer.finish():
                raise DamperwatchError(f"{str(path)!r} is still incomplete after generation")
    finally:
        if pool is not None:
            pool.shutdown()
    return path


def fill(writer: DatasetWriter, n_jobs: int = 1, backend: str | None = None,
         progress: bool | None = False, batch_size: int | None = None,
         task: Callable | None = None) -> dict[str, float]:
    """Compute the writer's missing records in parallel and write them as they finish.

    Parameters
    ----------
    writer : DatasetWriter
        The open file; only this process writes to it.
    n_jobs, backend, progress, batch_size
        As in :func:`generate`.
    task : callable, optional
        ``task(spec, indices, compression) -> (results, timings)`` run by the
        workers; default :func:`_compute_batch` (simulate and encode).

    Returns
    -------
    dict
        Worker-side seconds spent simulating and encoding, summed over records,
        and the number of records written.
    """
    pool = None
    if backend is None and _workers(n_jobs) > 1 and _fork_available():
        # Forked with the file open; the workers never touch it.
        _prepare_fork(writer.spec, writer.compression)
        pool = _ForkedPool(_workers(n_jobs), writer.spec, batch_size or MAX_BATCH)
    try:
        return _fill(writer, n_jobs, backend, progress, batch_size, task, pool)
    finally:
        if pool is not None:
            pool.shutdown()


def _batch_size(n_missing: int, n_jobs: int, batch_size: int | None) -> int:
    """Records per task: ``batch_size``, or enough tasks per worker, at most MAX_BATCH."""
    return batch_size or max(1, min(MAX_BATCH, math.ceil(
        n_missing / (TASKS_PER_WORKER * max(1, _workers(n_jobs))))))


def _fill(writer: DatasetWriter, n_jobs: int, backend: str | None, progress: bool | None,
          batch_size: int | None, task: Callable | None, pool,
          started: Iterator | None = None) -> dict[str, float]:
    """Write the missing records; ``started``: their results, already under way."""
    missing = writer.missing()
    totals = {"simulate": 0.0, "encode": 0.0, "records": 0}
    if not missing.size:
        return totals
    if started is None:
        started = _results(writer.spec, _batches(missing, _batch_size(
            missing.size, n_jobs, batch_size)), writer.compression, n_jobs, backend, task, pool)
    with _progress_bar(missing.size, progress, writer.path.name) as bar:
        for results, timings in started:
            for index, chunk, labels, crc in results:
                writer.write(index, chunk, labels, crc)
            bar.update(len(results))
            for key in totals:
                totals[key] += timings[key]
    return totals
