"""Detector names -> classes, imported only when asked for.

``"rms"`` and ``"kalman"`` are model-based (they work with no training data),
``"classifier"`` is learned from a dataset.
"""

from __future__ import annotations

import importlib
import importlib.util

from damperwatch.exceptions import ParameterError

__all__ = ["DEFAULT_DETECTOR", "DETECTORS", "available_detectors", "detector_class",
           "make_detector"]

#: ``name -> "module:Class"`` of every detector.
DETECTORS: dict[str, str] = {
    "rms": "damperwatch.detectors.rms:RMSDetector",
    "kalman": "damperwatch.detectors.kalman:KalmanDetector",
    "classifier": "damperwatch.detectors.classifiers:ClassifierDetector",
}
#: The detector used when none is named: model-based, so it needs no model file.
DEFAULT_DETECTOR = "rms"


def _module_exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def available_detectors() -> tuple[str, ...]:
    """Names of the detectors whose module is installed, in ``DETECTORS`` order."""
    return tuple(n for n, target in DETECTORS.items()
                 if _module_exists(target.partition(":")[0]))


def detector_class(name: str) -> type:
    """The detector class registered under ``name``.

    Parameters
    ----------
    name : str
        Registered detector name, a key of ``DETECTORS``.

    Raises
    ------
    ParameterError
        Unknown name, or a detector whose module is not available.
    """
    if name not in DETECTORS:
        raise ParameterError(f"unknown detector {name!r}; choose one of {', '.join(DETECTORS)}")
    module, _, cls = DETECTORS[name].partition(":")
    if not _module_exists(module):
        raise ParameterError(f"detector {name!r} is not available in this installation "
                             f"(module {module} is missing)")
    return getattr(importlib.import_module(module), cls)


def make_detector(name: str, **params):
    """A new, unfitted detector ``name`` with the given parameters.

    Parameters
    ----------
    name : str
        Registered detector name, a key of ``DETECTORS``.
    **params
        Keyword arguments passed to the detector's constructor.
    """
    return detector_class(name)(**params)
