"""Worker processes die with the process that started them.

joblib's loky workers (and their resource tracker) outlive a parent killed
with SIGKILL: nothing in the parent runs to stop them.  So every process that
imports damperwatch records its pid in the environment (inherited by the
processes it starts), and a process that finds another damperwatch process's
pid there, i.e. a worker, watches its parent from a daemon thread and exits
as soon as the parent is gone (``os.getppid()`` changes when a process is
re-parented).  Workers made by ``os.fork`` (multiprocessing's fork start
method) do not import anything: they start their watch from an at-fork hook.
A command-line process is nobody's worker: :func:`release` stops its watch
(``damperwatch.cli.main`` calls it).
"""

from __future__ import annotations

import os
import threading

__all__ = ["ENV", "POLL_SECONDS", "install", "release"]

#: Environment variable holding the pid of the damperwatch process that started us.
ENV = "DAMPERWATCH_PARENT_PID"
#: How often a worker checks its parent [s].
POLL_SECONDS = 0.5
_stop = threading.Event()


def _watch(parent: int) -> None:
    stop = _stop
    while not stop.wait(POLL_SECONDS):
        if os.getppid() != parent:
            os._exit(1)  # the parent is gone; no cleanup can matter to anyone now


def _plain_warnings() -> None:
    """In a worker: warnings in plain words, without the source path, once each."""
    import warnings

    warnings.formatwarning = lambda message, *args, **kwargs: \
        f"damperwatch: warning: {message}\n"
    warnings.simplefilter("once")


def _start_watch(parent: int) -> None:
    threading.Thread(target=_watch, args=(parent,), name="damperwatch-lifeline",
                     daemon=True).start()
    _plain_warnings()


def _after_fork_in_child() -> None:
    global _stop
    _stop = threading.Event()  # the parent's may be set (a command line released it)
    _start_watch(os.getppid())
    os.environ[ENV] = str(os.getpid())


def _is_worker() -> bool:
    """True in a multiprocessing or loky worker process (not a program's main process)."""
    import sys

    if "loky" in (sys.argv[0] if sys.argv else ""):
        return True
    mp = sys.modules.get("multiprocessing")
    return mp is not None and mp.current_process().name != "MainProcess"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def install() -> None:
    """Watch the parent if it is a damperwatch process; mark ourselves for our children.

    A worker whose damperwatch parent died while it was still starting (before
    this import) exits at once: nothing will ever send it work.
    """
    owner = os.environ.get(ENV)
    parent = os.getppid()
    if owner and owner != str(os.getpid()):
        if owner == str(parent):
            _start_watch(parent)
        elif _is_worker() and owner.isdigit() and not _pid_alive(int(owner)):
            os._exit(1)
    os.environ[ENV] = str(os.getpid())
    os.register_at_fork(after_in_child=_after_fork_in_child)


def release() -> None:
    """Stop watching the parent: this process runs on its own (a command line)."""
    _stop.set()
