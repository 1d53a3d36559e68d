"""Worker processes forked from this one, for ``evaluate`` and ``score`` with ``--jobs``.

joblib's loky workers are fresh interpreters: each imports numpy, scipy,
scikit-learn and damperwatch again (about a second of CPU per worker on a
2-core machine) and unpickles the detector with every task, so ``--jobs 2``
was slower than ``--jobs 1`` for a few dozen records.  On Linux the workers
are forked instead: they start in milliseconds with every module imported and
inherit the detector (``shared``), which is never pickled; only each task's
arguments and its result travel between the processes.  The work done is the
same function on the same inputs, so the results are those of one process.

Like loky, each worker runs its thread pools (BLAS, OpenMP) with
``cpu_count // workers`` threads (at least 1): the workers do not oversubscribe
the cores, and OpenMP (scikit-learn's) never waits in a forked child on the
parent's pool threads, which a fork does not copy.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
from collections import deque
from collections.abc import Callable, Iterable

__all__ = ["fork_available", "forked_map", "use_fork", "workers_for"]

#: What the forked workers run: (function, shared), set just before forking.
_STATE: tuple[Callable, object] | None = None
#: Tasks in flight per worker: enough to keep it busy, few enough for flat memory.
TASKS_PER_WORKER = 2


def fork_available() -> bool:
    """Whether workers can be forked here (Linux, with multiprocessing's fork)."""
    import multiprocessing

    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


def use_fork(n_jobs: int) -> bool:
    """Whether ``n_jobs`` workers are forked here rather than started by joblib.

    Forked on Linux when joblib would use its default (loky) backend; inside a
    ``joblib.parallel_config`` of another backend (threads, Dask) joblib runs them.

    Parameters
    ----------
    n_jobs : int
        Worker processes asked for (-1 = all cores; 1 = none).
    """
    if n_jobs == 1 or not fork_available() or workers_for(n_jobs) == 1:
        return False  # one worker (e.g. -2 on 2 cores): joblib runs it in this process
    from joblib.parallel import get_active_backend

    return type(get_active_backend()[0]).__name__ == "LokyBackend"


def workers_for(n_jobs: int) -> int:
    """Worker processes for ``n_jobs`` (joblib's rule: -1 = all cores, -2 = all but one).

    Parameters
    ----------
    n_jobs : int
        Worker processes asked for.
    """
    from joblib import effective_n_jobs

    return max(1, effective_n_jobs(n_jobs))


def _init(threads: int) -> None:
    """In each worker: leave Ctrl-C to the parent, die with it, bound its thread pools."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the pool and reports
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=threads)
    except ImportError:
        pass


def _call(*args):
    function, shared = _STATE
    return function(shared, *args)


def forked_map(function: Callable, tasks: Iterable[tuple], workers: int,
               shared: object = None) -> list:
    """``[function(shared, *task) for task in tasks]``, computed by forked workers.

    Parameters
    ----------
    function : callable
        ``function(shared, *task)``; a module-level function (it is inherited,
        not pickled, but its results are).
    tasks : iterable of tuple
        Arguments of each call, pickled to the worker.  Consumed lazily: at most
        ``TASKS_PER_WORKER x workers`` are in flight, so a generator of large
        tasks (records read from a file) keeps memory flat.
    workers : int
        Worker processes, >= 1.
    shared : object
        Inherited by every worker with the fork (e.g. the detector).

    Returns
    -------
    list
        The results, in the order of ``tasks``.  A task's exception is raised
        here (the remaining tasks are cancelled).
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    global _STATE
    threads = max(1, (os.cpu_count() or 1) // max(1, workers))
    _STATE = (function, shared)
    # The inherited heap moves to the collector's permanent generation: the
    # workers' collections then never walk (and so never copy) it.
    gc.freeze()
    executor = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"),
                                   initializer=_init, initargs=(threads,))
    results: list = []
    pending: deque = deque()
    try:
        for task in tasks:
            pending.append(executor.submit(_call, *task))
            if len(pending) >= TASKS_PER_WORKER * workers:
                results.append(pending.popleft().result())
        while pending:
            results.append(pending.popleft().result())
    finally:
        for future in pending:
            future.cancel()
        executor.shutdown(wait=True, cancel_futures=True)
        _STATE = None
        gc.unfreeze()
    return results
