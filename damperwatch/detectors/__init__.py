"""Detectors: which damper failed and how badly, from frame accelerations.

All share :class:`~damperwatch.detectors.base.DamperDetector`: fit on records,
per-class scores (higher = more support; rows sum to 1), one fault score
``1 - P(none)`` (higher = more faulty) thresholded in one place, and a severity
estimate as the remaining damping fraction of the failed damper.
"""

from damperwatch.detectors.base import (
    FAULT_LABELS,
    LABELS,
    DamperDetector,
    Detection,
    check_points,
    check_records,
)
from damperwatch.detectors.persistence import load_detector, save_detector
from damperwatch.detectors.registry import (
    DEFAULT_DETECTOR,
    DETECTORS,
    available_detectors,
    detector_class,
    make_detector,
)

__all__ = [
    "DEFAULT_DETECTOR",
    "DETECTORS",
    "FAULT_LABELS",
    "LABELS",
    "DamperDetector",
    "Detection",
    "available_detectors",
    "check_points",
    "check_records",
    "detector_class",
    "load_detector",
    "make_detector",
    "save_detector",
]
