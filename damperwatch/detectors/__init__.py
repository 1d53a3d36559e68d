"""Detectors: which damper failed and how badly, from frame accelerations.

All share :class:`~damperwatch.detectors.base.DamperDetector`: fit on records,
per-class scores (higher = more support; rows sum to 1), one fault score
``1 - P(none)`` (higher = more faulty) thresholded in one place, and a severity
estimate as the remaining damping fraction of the failed damper.
"""
