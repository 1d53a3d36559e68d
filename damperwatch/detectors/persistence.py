"""Saving and loading fitted detectors with skops: trusted types only, never pickle.

A model file is a skops archive holding ``{"format": "damperwatch-detector",
"format_version": 1, "damperwatch_version": ..., "detector_name": ...,
"detector": <the fitted detector>}``.  Loading first lists the types the file
would instantiate beyond skops' own safe set (``skops.io.get_untrusted_types``)
and refuses the file, naming them, unless every one is among
:func:`trusted_types` (declared by each detector class); only then is it
loaded, with exactly those types trusted.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

from damperwatch import __version__
from damperwatch.exceptions import DamperwatchError, ModelFileError

__all__ = ["COMMON_TRUSTED_TYPES", "FORMAT", "FORMAT_VERSION", "load_detector", "save_detector",
           "trusted_types"]

#: Marker stored in every damperwatch model file.
FORMAT = "damperwatch-detector"
#: Version of the file layout; a file with a higher one was written by a newer damperwatch.
FORMAT_VERSION = 1

#: Types every damperwatch model file may hold beyond skops' default safe set
#: (built-ins, numpy, scipy and most scikit-learn estimators): the parameter
#: objects a detector keeps (its vehicle, damper states, track settings).
COMMON_TRUSTED_TYPES: tuple[str, ...] = (
    "damperwatch.simulators.parameters.BogieParameters",
    "damperwatch.simulators.parameters.DamperState",
    "damperwatch.simulators.track.TrackSettings",
)


def trusted_types() -> tuple[str, ...]:
    """Every type a model file may hold: collected from the detector classes.

    Each registered detector class declares, in its class attribute
    ``trusted_types``, the types its fitted state holds beyond skops' safe set
    (its own feature transformers, the scikit-learn internals of its models);
    the class itself and ``COMMON_TRUSTED_TYPES`` are always trusted.  A new
    detector thus extends the list where it is defined, not here.

    Returns
    -------
    tuple of str
        Fully qualified type names, sorted.
    """
    from damperwatch.detectors.registry import available_detectors, detector_class

    names = set(COMMON_TRUSTED_TYPES)
    for name in available_detectors():
        cls = detector_class(name)
        names.add(f"{cls.__module__}.{cls.__qualname__}")
        names.update(getattr(cls, "trusted_types", ()))
    return tuple(sorted(names))


def _untrusted(path: Path) -> list[str]:
    import skops.io

    try:
        untrusted = skops.io.get_untrusted_types(file=path)
    except Exception as exc:
        raise ModelFileError(f"{str(path)!r} is not a readable damperwatch model file "
                             f"({type(exc).__name__}: {exc})") from None
    allowed = trusted_types()
    refused = sorted(t for t in untrusted if t not in allowed)
    if refused:
        raise ModelFileError(
            f"refusing to load {str(path)!r}: it holds types damperwatch does not trust "
            f"({', '.join(refused)}); only damperwatch detector files can be loaded"
        )
    return list(untrusted)


def save_detector(detector, path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Save a fitted detector as a skops file, atomically.

    Parameters
    ----------
    detector : DamperDetector
        A fitted detector.
    path : path-like
        Output file (``.skops`` by convention).
    overwrite : bool
        Replace an existing file (default False: an existing file is an error).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ModelFileError
        If ``detector`` is not a fitted damperwatch detector, or holds a type
        that :func:`load_detector` would refuse (so no unloadable file is written).
    """
    import skops.io
    from sklearn.exceptions import NotFittedError
    from sklearn.utils.validation import check_is_fitted

    from damperwatch.atomic import atomic_output
    from damperwatch.detectors.base import DamperDetector

    if not isinstance(detector, DamperDetector):
        raise ModelFileError(f"can only save damperwatch detectors, not a "
                             f"{type(detector).__name__}")
    try:
        check_is_fitted(detector)
    except NotFittedError:
        raise ModelFileError(f"the {detector.name} detector is not fitted; fit it before "
                             "saving") from None
    payload = {"format": FORMAT, "format_version": FORMAT_VERSION,
               "damperwatch_version": __version__, "detector_name": detector.name,
               "detector": detector}
    with atomic_output(path, overwrite) as tmp:
        skops.io.dump(payload, tmp, compression=zipfile.ZIP_DEFLATED)
        try:
            _untrusted(tmp)
        except ModelFileError as exc:
            raise ModelFileError(f"cannot save the {detector.name} detector: "
                                 f"{str(exc).split(': ', 1)[-1]}") from None
    return Path(path)


def load_detector(path: str | os.PathLike):
    """Load a detector saved by :func:`save_detector`, trusting only :func:`trusted_types`.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    DamperDetector
        The fitted detector.

    Raises
    ------
    ModelFileError
        Missing file; not a skops archive (pickle files are never loaded);
        holds untrusted types (named); no damperwatch format marker; written
        by a newer damperwatch.
    """
    import skops.io

    from damperwatch.detectors.base import DamperDetector

    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"model file {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):
        raise ModelFileError(f"{str(path)!r} is not a damperwatch model file (not a skops "
                             "archive; damperwatch never loads pickle files)")
    trusted = _untrusted(path)
    try:
        payload = skops.io.load(path, trusted=trusted)
    except DamperwatchError:
        raise
    except Exception as exc:
        raise ModelFileError(f"{str(path)!r} could not be loaded as a damperwatch model "
                             f"({type(exc).__name__}: {exc})") from None
    if not (isinstance(payload, dict) and payload.get("format") == FORMAT):
        raise ModelFileError(f"{str(path)!r} is a skops file but not a damperwatch model "
                             f"(no {FORMAT!r} marker)")
    version = payload.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ModelFileError(
            f"{str(path)!r} has model format version {version!r}, this damperwatch "
            f"({__version__}) reads up to {FORMAT_VERSION}; upgrade damperwatch"
        )
    detector = payload.get("detector")
    if not isinstance(detector, DamperDetector):
        raise ModelFileError(f"{str(path)!r} holds no damperwatch detector")
    return detector
