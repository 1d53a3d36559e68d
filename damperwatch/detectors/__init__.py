"""Detectors: which damper failed and how badly, from frame accelerations.

All share :class:`~damperwatch.detectors.base.DamperDetector`: fit on records,
per-class scores (higher = more support; rows sum to 1), one fault score
``1 - P(none)`` (higher = more faulty) thresholded in one place, and a severity
estimate as the remaining damping fraction of the failed damper.
"""

import importlib
import importlib.util

#: Public name -> submodule.  Imported on first use (PEP 562), so that
#: ``import damperwatch.detectors.registry`` -- every command line builds its
#: ``--detector`` choices from it -- does not pull in scikit-learn and scipy
#: (about a second of start-up, longer than generating 100 records).
_EXPORTS = {
    "FAULT_LABELS": "base", "LABELS": "base", "DamperDetector": "base",
    "Detection": "base", "check_points": "base", "check_records": "base",
    "load_detector": "persistence", "save_detector": "persistence",
    "DEFAULT_DETECTOR": "registry", "DETECTORS": "registry",
    "available_detectors": "registry", "detector_class": "registry",
    "make_detector": "registry", "simulated_margin": "point_margins",
    "HealthyFamily": "detection_bound", "RecordModel": "detection_bound",
    "least_favourable": "detection_bound", "llr_moments": "detection_bound",
    "np_power": "detection_bound",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}"):
        return importlib.import_module(f"{__name__}.{name}")  # a submodule, e.g. .base
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = [
    "DEFAULT_DETECTOR",
    "DETECTORS",
    "FAULT_LABELS",
    "LABELS",
    "DamperDetector",
    "Detection",
    "HealthyFamily",
    "RecordModel",
    "available_detectors",
    "check_points",
    "check_records",
    "detector_class",
    "least_favourable",
    "llr_moments",
    "load_detector",
    "make_detector",
    "np_power",
    "save_detector",
    "simulated_margin",
]
