"""Detector names -> classes, imported only when asked for.

One row per detector (:data:`REGISTRY`) says where its class lives and whether
it needs training data; the command line derives its ``--detector`` choices
and its "needs a model file" rule from it.  ``"rms"`` and ``"kalman"`` are
model-based (they work with no training data), ``"classifier"`` is learned
from a dataset.
"""

from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass

from damperwatch.exceptions import ParameterError

__all__ = ["DEFAULT_DETECTOR", "DETECTORS", "REGISTRY", "DetectorEntry", "available_detectors",
           "check_fitted_without_data", "detector_class", "detector_names", "make_detector",
           "model_based_detectors", "needs_training"]


@dataclass(frozen=True)
class DetectorEntry:
    """One registered detector.

    Parameters
    ----------
    name : str
        The name used on the command line and in model files.
    target : str
        ``"module:Class"`` of its class.
    needs_training : bool
        True if it must be fitted on a dataset (and so needs a model file on
        the command line); False for model-based detectors fitted with no data.
    """

    name: str
    target: str
    needs_training: bool


#: Every detector, in the order the command line lists them.
REGISTRY: tuple[DetectorEntry, ...] = (
    DetectorEntry("rms", "damperwatch.detectors.rms:RMSDetector", False),
    DetectorEntry("kalman", "damperwatch.detectors.kalman:KalmanDetector", False),
    DetectorEntry("classifier", "damperwatch.detectors.classifiers:ClassifierDetector", True),
)
#: ``name -> "module:Class"`` of every detector.
DETECTORS: dict[str, str] = {e.name: e.target for e in REGISTRY}
#: The detector used when none is named: model-based, so it needs no model file; the one
#: that holds its false-alarm rate on the stress set (docs/evaluation.md).
DEFAULT_DETECTOR = "kalman"


def _module_exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def available_detectors() -> tuple[str, ...]:
    """Names of the detectors whose module is installed, in ``DETECTORS`` order."""
    return tuple(n for n, target in DETECTORS.items()
                 if _module_exists(target.partition(":")[0]))


def detector_names() -> tuple[str, ...]:
    """Names of every registered detector (the command line's ``--detector`` choices)."""
    return tuple(e.name for e in REGISTRY)


def needs_training(name: str) -> bool:
    """True if detector ``name`` must be trained on a dataset before it can score.

    Parameters
    ----------
    name : str
        Registered detector name.
    """
    for entry in REGISTRY:
        if entry.name == name:
            return entry.needs_training
    raise ParameterError(f"unknown detector {name!r}; choose one of {', '.join(DETECTORS)}")


def model_based_detectors() -> tuple[str, ...]:
    """Installed detectors that need no training data, in registry order."""
    return tuple(n for n in available_detectors() if not needs_training(n))


def check_fitted_without_data(name: str) -> None:
    """ParameterError naming the fix if detector ``name`` cannot run without a model file.

    Parameters
    ----------
    name : str
        Registered detector name.
    """
    if needs_training(name):
        others = " or ".join(model_based_detectors())
        raise ParameterError(
            f"the {name} detector needs training: pass --model MODEL (make one with "
            f"damperwatch train --detector {name})" + (f", or use --detector {others}"
                                                       if others else ""))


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
