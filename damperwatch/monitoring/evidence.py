"""Per-run evidence: what one scored record says about each damper.

Two quantities per run and per damper, both from a detector's public outputs:

``remaining``
    ``detector.remaining_fraction(records, [damper] * n)``: the damper's
    estimated remaining damping, as a fraction of the bogie's own c_b.  For the
    Kalman bank it is the vertex of the parabola through the profiled
    log-likelihoods of that damper's levels, so it moves continuously with a
    mild loss that no fault hypothesis of the bank covers (0.8-0.9 of c_b lies
    between the top fault level and the healthy band).
``llr``
    The detector's log-likelihood ratio "that damper lost damping" against
    "healthy" [nats]: for the Kalman bank (a detector with ``log_likelihood``
    and ``hypothesis_labels_``) the best profiled log-likelihood over the
    damper's hypotheses minus the healthy hypothesis's, over the whole record;
    for any other detector ``log(score[damper] / score["none"])`` of its class
    scores (floored at 1e-300).  Stored in the history for reference.

The sequential test (:mod:`damperwatch.monitoring.sequential`) runs on
:func:`loss_llr`, the Gaussian log-likelihood ratio of a loss of ``design_loss``
of c_b in the ``remaining`` estimate, against the vehicle's own healthy
baseline.  Why not the detector's ``llr`` directly: measured on one bogie off
the model (1 km runs, 60-160 km/h), the healthy per-sample ``llr`` of a
damper spreads over 0.3-0.8 nats per sample around means of -0.3 to -0.9
(it follows the speed and the track), while a damper at 0.9 of c_b moves it by
about 0.4: half a standard deviation per run.  Its ``remaining`` estimate
moves by about 4 healthy standard deviations (0.95 against 0.997, sd 0.012).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from damperwatch.detectors.base import LABELS
from damperwatch.records import Record

__all__ = ["DAMPERS", "RunEvidence", "detector_llr", "loss_llr", "run_evidence"]

#: Dampers (corner names) in column order.
DAMPERS: tuple[str, ...] = LABELS[1:]
_TINY = 1e-300


@dataclass(frozen=True)
class RunEvidence:
    """A detector's evidence from one run.

    Attributes
    ----------
    verdict : str
        Single-run verdict: "none" or the failed damper.
    fault_score : float
        ``1 - P(none)``.
    scores : dict of str to float
        Class scores over ``LABELS``.
    remaining : dict of str to float
        Remaining damping of each damper, fraction of c_b.
    llr : dict of str to float
        Each damper's log-likelihood ratio against healthy [nats] (:func:`detector_llr`).
    """

    verdict: str
    fault_score: float
    scores: dict
    remaining: dict
    llr: dict


def detector_llr(detector, records: Sequence[Record]) -> np.ndarray:
    """Each damper's log-likelihood ratio against healthy, shape (n_records, 4) [nats].

    Parameters
    ----------
    detector : DamperDetector
        A fitted detector.
    records : sequence of Record
        The runs.

    Returns
    -------
    ndarray, shape (n_records, 4)
        Columns ``DAMPERS``.  Kalman bank: best profiled log-likelihood of the
        damper's hypotheses minus the healthy one's (whole record); other
        detectors: log ratio of the damper's class score to "none"'s.
    """
    labels = getattr(detector, "hypothesis_labels_", None)
    if hasattr(detector, "log_likelihood") and labels is not None:
        return _llr(detector, detector.log_likelihood(records), None)
    return _llr(detector, None, detector.class_scores(records))


def _llr(detector, ll, scores) -> np.ndarray:
    """Per-damper LLR from hypothesis log-likelihoods ``ll`` if given, else from ``scores``."""
    labels = getattr(detector, "hypothesis_labels_", None)
    if ll is not None and labels is not None:
        ll, labels = np.asarray(ll), np.asarray(labels)
        best = np.column_stack([ll[:, labels == lab].max(axis=1) for lab in LABELS])
        return best[:, 1:] - best[:, [0]]
    scores = np.maximum(np.asarray(scores), _TINY)
    return np.log(scores[:, 1:]) - np.log(scores[:, [0]])


def run_evidence(detector, records: Sequence[Record]) -> list[RunEvidence]:
    """Verdict, class scores, remaining fraction and LLR of every damper, per run.

    Parameters
    ----------
    detector : DamperDetector
        A fitted detector.
    records : sequence of Record
        The runs (speed set, the detector's points present).

    Returns
    -------
    list of RunEvidence
        One per record.
    """
    records = list(records)
    n = len(records)
    if hasattr(detector, "evidence"):  # model-based: everything from one pass
        ev = detector.evidence(records)
        detections = detector.verdicts(ev.classes, ev.severity)
        remaining = np.column_stack([ev.severity([d] * n) for d in DAMPERS])
        ll = ev.details if isinstance(ev.details, np.ndarray) else getattr(ev.details, "ll",
                                                                             None)
        llr = _llr(detector, ll, ev.classes)
    else:
        detections = detector.detect(records)
        remaining = np.column_stack([detector.remaining_fraction(records, [d] * n)
                                     for d in DAMPERS])
        llr = detector_llr(detector, records)
    return [RunEvidence(det.damper, float(det.fault_score),
                        {k: float(v) for k, v in det.scores.items()},
                        dict(zip(DAMPERS, map(float, remaining[i]))),
                        dict(zip(DAMPERS, map(float, llr[i]))))
            for i, det in enumerate(detections)]


def loss_llr(remaining: np.ndarray, baseline: Mapping[str, float] | np.ndarray,
             scale: Mapping[str, float] | np.ndarray, design_loss: float) -> np.ndarray:
    """Per-run log-likelihood ratio of "the damper lost ``design_loss`` of c_b" against healthy.

    With the healthy estimate ``r ~ N(mu0, s^2)`` and the lost one
    ``r ~ N(mu0 - delta, s^2)``::

        l = (delta / s^2) (mu0 - r) - delta^2 / (2 s^2)

    Parameters
    ----------
    remaining : ndarray, shape (n_runs, 4)
        Remaining-fraction estimates, columns ``DAMPERS``.
    baseline, scale : mapping or ndarray, shape (4,)
        Healthy mean ``mu0`` and standard deviation ``s`` of each damper's
        estimate (fractions of c_b).
    design_loss : float
        The loss ``delta`` the test is tuned to (fraction of c_b).

    Returns
    -------
    ndarray, shape (n_runs, 4)
        Nats; positive favours the loss.
    """
    def vec(v):
        return np.array([v[d] for d in DAMPERS], float) if isinstance(v, Mapping) \
            else np.asarray(v, float)

    mu0, s = vec(baseline), vec(scale)
    r = np.atleast_2d(np.asarray(remaining, float))
    return (design_loss / s**2) * (mu0 - r) - design_loss**2 / (2 * s**2)
