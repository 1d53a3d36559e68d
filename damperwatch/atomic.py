"""Write output files all at once or not at all."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from damperwatch.exceptions import DamperwatchError

__all__ = ["atomic_output", "check_writable"]


def check_writable(path: str | os.PathLike, overwrite: bool = True) -> Path:
    """Fail early, with a clear message, if ``path`` cannot be written.

    Parameters
    ----------
    path : path-like
        The file that will be written.
    overwrite : bool
        If False, an existing file is an error.
    """
    path = Path(path)
    if path.is_dir():
        raise DamperwatchError(f"output path {str(path)!r} is a directory; give a file name")
    if not overwrite and path.exists():
        raise DamperwatchError(
            f"output file {str(path)!r} already exists; pass --overwrite to replace it"
        )
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise DamperwatchError(
            f"cannot write {str(path)!r}: folder {str(parent)!r} does not exist"
        )
    if not os.access(parent, os.W_OK):
        raise DamperwatchError(
            f"cannot write {str(path)!r}: folder {str(parent)!r} is not writable"
        )
    return path


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched,
    so a failed run never leaves a partial or overwritten file.
    """
    target = check_writable(path, overwrite)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent
                               if str(target.parent) else ".")
    os.close(fd)
    # mkstemp makes the file private (0600); give it the usual umask-derived mode.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
