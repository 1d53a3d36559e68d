"""Write output files all at once or not at all, and never over an input.

* :func:`atomic_output`: one file, written to a temporary sibling and renamed
  onto its name once complete.
* :func:`atomic_folder`: several files, written into a temporary sibling
  folder and published at once (a rename if the folder is new; otherwise each
  entry is moved in, the folder's *marker* file removed first and moved in
  last, so a half-published folder never looks finished).
* :func:`check_outputs`: every output of a command checked before any work:
  writable, not clobbered without ``--overwrite``, not one of the inputs.
* :func:`file_lock`: an advisory lock (``fcntl.flock``) on a sibling lock file
  for as long as a file is written.

Temporary names carry the writer's process id (``.NAME.PID.XXXX.part``,
``.NAME.PID.XXXX.tmp``), so that the next run removes those left by a run
that was killed (:func:`remove_stale`) and leaves those of a live one alone.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

from damperwatch.exceptions import DamperwatchError

__all__ = ["atomic_folder", "atomic_output", "check_not_input", "check_outputs",
           "check_writable", "file_lock", "publish_folder", "remove_stale"]

_STALE = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[^.]+\.(?:part|tmp)$")
#: Temporaries of damperwatch versions that did not name the writer's pid
#: (``.NAME.XXXXXXXX.part``): removed once untouched for this long [s].
_OLD_STALE = re.compile(r"^\.(?P<name>.+)\.[a-z0-9_]{8}\.part$")
OLD_STALE_SECONDS = 3600.0


def _parent(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True


def _is_stale(entry: Path, name: str, now: float) -> bool:
    """Is ``entry`` a temporary of output ``name`` whose writer is gone?"""
    match = _STALE.match(entry.name)
    if match:
        return match["name"] == name and not _alive(int(match["pid"]))
    old = _OLD_STALE.match(entry.name)
    if not old or old["name"] != name:
        return False
    try:
        return now - entry.stat().st_mtime >= OLD_STALE_SECONDS
    except OSError:
        return False


def remove_stale(path: str | os.PathLike) -> list[Path]:
    """Remove temporary siblings of ``path`` left by writers that are no longer running.

    Parameters
    ----------
    path : path-like
        An output file or folder; its temporaries are ``.NAME.PID.*.part``
        (files) and ``.NAME.PID.*.tmp`` (folders) beside it, and the
        ``.NAME.XXXXXXXX.part`` of earlier versions once an hour old.

    Returns
    -------
    list of Path
        What was removed.
    """
    path = Path(path)
    folder = _parent(path)
    removed = []
    if not folder.is_dir():
        return removed
    now = time.time()
    for entry in folder.iterdir():
        if not _is_stale(entry, path.name, now):
            continue
        with contextlib.suppress(OSError):
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed.append(entry)
    return removed


def check_not_input(path: str | os.PathLike, inputs: Iterable[str | os.PathLike] = ()) -> None:
    """Raise DamperwatchError if output ``path`` is one of ``inputs`` (same file).

    Parameters
    ----------
    path : path-like
        An output file or folder.
    inputs : iterable of path-like
        The command's input files.
    """
    path = Path(path)
    for source in inputs:
        source = Path(source)
        same = False
        if path.exists() and source.exists():
            with contextlib.suppress(OSError):
                same = os.path.samefile(path, source)
        same = same or path.resolve() == source.resolve()
        if same:
            raise DamperwatchError(
                f"output {str(path)!r} is the input {str(source)!r}: writing it would destroy "
                "the input; give another output name (-o)")


def check_writable(path: str | os.PathLike, overwrite: bool = True,
                   inputs: Iterable[str | os.PathLike] = (), create_folder: bool = False
                   ) -> Path:
    """Fail early, with a clear message, if ``path`` cannot be written.

    Parameters
    ----------
    path : path-like
        The file that will be written.
    overwrite : bool
        If False, an existing file is an error.
    inputs : iterable of path-like
        Input files the output must not be.
    create_folder : bool
        The folder of ``path`` will be created if missing: its nearest existing
        ancestor must then be a writable folder.
    """
    path = Path(path)
    check_not_input(path, inputs)
    if path.is_dir():
        raise DamperwatchError(f"output path {str(path)!r} is a directory; give a file name")
    if not overwrite and path.exists():
        raise DamperwatchError(
            f"output file {str(path)!r} already exists; pass --overwrite to replace it"
        )
    if path.exists() and not path.stat().st_mode & 0o222:
        raise DamperwatchError(f"output file {str(path)!r} is read-only; make it writable "
                               "(chmod u+w) if it is to be replaced, or write elsewhere")
    parent = _parent(path)
    if create_folder:
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
    if not parent.is_dir():
        raise DamperwatchError(
            f"cannot write {str(path)!r}: folder {str(parent)!r} does not exist"
        )
    if not os.access(parent, os.W_OK):
        raise DamperwatchError(
            f"cannot write {str(path)!r}: folder {str(parent)!r} is not writable"
        )
    return path


def check_outputs(outputs: Iterable[str | os.PathLike], overwrite: bool = False,
                  inputs: Iterable[str | os.PathLike] = (), create_folder: bool = True
                  ) -> list[Path]:
    """Check every output of a command before any work (see :func:`check_writable`).

    Parameters
    ----------
    outputs : iterable of path-like
        Every file the command will write.
    overwrite : bool
        Existing outputs may be replaced.
    inputs : iterable of path-like
        The command's inputs, which no output may be.
    create_folder : bool
        The outputs' folders will be created if missing (default True).

    Returns
    -------
    list of Path
    """
    inputs = list(inputs)
    return [check_writable(p, overwrite, inputs, create_folder) for p in outputs]


def _umask_mode(path: str, mode: int) -> None:
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, mode & ~umask)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched,
    so a failed run never leaves a partial or overwritten file; the
    temporaries of killed runs are removed first (:func:`remove_stale`).

    Parameters
    ----------
    path : path-like
        The file to write.
    overwrite : bool
        Replace an existing file (default True).
    """
    target = check_writable(path, overwrite)
    remove_stale(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".part",
                               dir=_parent(target))
    os.close(fd)
    # mkstemp makes the file private (0600); give it the usual umask-derived mode.
    _umask_mode(tmp, 0o666)
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def publish_folder(staged: Path, dest: Path, marker: str | None = None) -> None:
    """Move the entries of folder ``staged`` into ``dest``; ``staged`` is consumed.

    A new ``dest`` is one rename.  Into an existing one, the entry ``marker``
    (the file that says the folder is complete) is removed first and moved in
    last, so that an interrupted publication never looks finished; replaced
    entries go into ``staged`` and are deleted with it.

    Parameters
    ----------
    staged : Path
        The complete temporary folder (a sibling of ``dest``).
    dest : Path
        The output folder.
    marker : str, optional
        Name of the entry that marks ``dest`` as complete.
    """
    import logging

    logging.getLogger("damperwatch").debug("publishing %s into %s (marker %s)", staged, dest,
                                           marker)
    if not dest.exists():
        os.rename(staged, dest)
        return
    trash = staged / f".replaced.{os.getpid()}"
    trash.mkdir()
    if marker and (dest / marker).exists():
        os.rename(dest / marker, trash / marker)
    entries = sorted((e for e in staged.iterdir() if e != trash),
                     key=lambda e: (e.name == marker, e.name))
    for entry in entries:
        target = dest / entry.name
        if target.is_dir() and not target.is_symlink():
            os.rename(target, trash / entry.name)
        os.replace(entry, target)


@contextlib.contextmanager
def atomic_folder(dest: str | os.PathLike, marker: str | None = None) -> Iterator[Path]:
    """Yield a temporary sibling folder of ``dest``; publish its files on success.

    Write every output into the yielded folder; on success they appear in
    ``dest`` together (:func:`publish_folder`), on any exception nothing in
    ``dest`` changes.  The temporary folders of killed runs are removed first.

    Parameters
    ----------
    dest : path-like
        The output folder (created if missing).
    marker : str, optional
        The entry that marks ``dest`` as complete (moved in last).
    """
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise DamperwatchError(f"output folder {str(dest)!r} is a file; give a folder name")
    parent = _parent(dest)
    parent.mkdir(parents=True, exist_ok=True)
    remove_stale(dest)
    staged = Path(tempfile.mkdtemp(prefix=f".{dest.name}.{os.getpid()}.", suffix=".tmp",
                                   dir=parent))
    _umask_mode(str(staged), 0o777)
    try:
        yield staged
        publish_folder(staged, dest, marker)
    finally:
        if staged.exists():
            shutil.rmtree(staged, ignore_errors=True)


@contextlib.contextmanager
def file_lock(path: str | os.PathLike, what: str = "writing") -> Iterator[Path]:
    """Hold an advisory exclusive lock on ``path`` (a sibling ``.NAME.lock`` file).

    Another process asking for the same lock is refused at once with a
    DamperwatchError; the lock goes with the process, so a killed writer
    never leaves it held.

    Parameters
    ----------
    path : path-like
        The file being written.
    what : str
        What the holder does, for the message.
    """
    import fcntl

    path = Path(path)
    lock = _parent(path) / f".{path.name}.lock"
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
            raise DamperwatchError(
                f"another process{f' (pid {holder})' if holder else ''} is {what} "
                f"{str(path)!r}; wait for it to finish or write to another file (-o)") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield lock
    finally:
        os.close(fd)
