"""An opt-in store of the Kalman bank's compact filters on disk, shared across processes.

In one process the Kalman detector keeps every filter it builds
(:func:`damperwatch.detectors.kalman._modal_filter`, 8192 of them), so the
records of one bogie pay each model once.  ``damperwatch score`` run once per
file starts afresh every time and builds them all again (about 80 models, some
4 ms each, per 2 km record).  With the environment variable
``DAMPERWATCH_KALMAN_CACHE`` naming a directory, each filter built is also
written there and read back by later processes instead of being built again.

What is stored is the filter's modal form (``mu``, ``forcing``, ``output``,
``S``, ``log det S``: a few kB) in ``.npz`` files read with
``allow_pickle=False`` (nothing is ever unpickled), named by a hash of the
model's arguments and kept under a fingerprint of the code that builds the
models (the source of ``damperwatch.detectors`` and
``damperwatch.simulators``, numpy's and scipy's versions, the machine): a
changed package or library never reads another's filters.  A file that cannot
be read (partial, corrupt, foreign) counts as missing and is built and written
again; files are written to a temporary name and renamed, so a reader never
sees half a file.  A filter read back is the one built, bit for bit.
"""

from __future__ import annotations

import hashlib
import os
import platform
import tempfile
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np

__all__ = ["ENV_VAR", "FIELDS", "FilterStore", "code_fingerprint", "filter_store"]

#: Environment variable naming the store's directory (unset or empty: no store).
ENV_VAR = "DAMPERWATCH_KALMAN_CACHE"
#: Arrays of a stored filter.
FIELDS: tuple[str, ...] = ("mu", "forcing", "output", "S", "logdet_S")


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of what the stored filters depend on: the package's model code and libraries.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    import scipy

    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for sub in ("detectors", "simulators"):
        for path in sorted((root / sub).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    digest.update(f"numpy {np.__version__} scipy {scipy.__version__} "
                  f"{platform.machine()} {platform.system()}".encode())
    return digest.hexdigest()


class FilterStore:
    """Compact filters on disk, one ``.npz`` file per model.

    Parameters
    ----------
    directory : str or Path
        Where the files go (created if missing), in a subdirectory named by
        :func:`code_fingerprint`.

    Attributes
    ----------
    hits : int
        Filters read back so far.
    """

    def __init__(self, directory: str | os.PathLike) -> None:
        self.directory = Path(directory) / code_fingerprint()[:16]
        self.directory.mkdir(parents=True, exist_ok=True)
        self._warned = False
        self.hits = 0

    def _path(self, key: str) -> Path:
        return self.directory / (hashlib.sha256(key.encode()).hexdigest()[:32] + ".npz")

    def load(self, key: str) -> dict[str, np.ndarray] | None:
        """The stored arrays of the model ``key`` (its arguments' repr), or None.

        Parameters
        ----------
        key : str

        Returns
        -------
        dict of str to ndarray, or None
            ``FIELDS`` of the filter; None if missing or unreadable.
        """
        try:
            with np.load(self._path(key), allow_pickle=False) as data:
                if str(data["key"]) != key:  # a hash collision, or a foreign file
                    return None
                out = {name: np.array(data[name]) for name in FIELDS}
        except (OSError, KeyError, ValueError, EOFError):
            return None
        self.hits += 1
        return out

    def save(self, key: str, arrays: dict[str, np.ndarray]) -> None:
        """Store the filter of the model ``key`` (atomically; a failure only warns once).

        Parameters
        ----------
        key : str
        arrays : dict of str to ndarray
            ``FIELDS`` of the filter.
        """
        path = self._path(key)
        try:
            fd, tmp = tempfile.mkstemp(dir=self.directory, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as fh:
                    np.savez(fh, key=np.array(key), **{n: arrays[n] for n in FIELDS})
                os.replace(tmp, path)
            except BaseException:
                os.unlink(tmp)
                raise
        except OSError as exc:
            if not self._warned:
                warnings.warn(f"cannot write the Kalman filter store {self.directory} "
                              f"({exc}); filters are built in memory only", stacklevel=2)
                self._warned = True


_STORES: dict[str, FilterStore | None] = {}


def filter_store() -> FilterStore | None:
    """The store named by ``DAMPERWATCH_KALMAN_CACHE``, or None if unset (or unusable).

    Returns
    -------
    FilterStore or None
    """
    directory = os.environ.get(ENV_VAR, "")
    if not directory:
        return None
    if directory not in _STORES:
        try:
            _STORES[directory] = FilterStore(directory)
        except OSError as exc:
            warnings.warn(f"{ENV_VAR}={directory!r} is not a usable directory ({exc}); "
                          "Kalman filters are built in memory only", stacklevel=2)
            _STORES[directory] = None
    return _STORES[directory]
