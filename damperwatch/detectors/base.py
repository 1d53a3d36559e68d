"""The interface every damper detector shares.

Inputs are sequences of :class:`~damperwatch.records.Record` (each with its
``speed_kmh`` and its channels); a detector uses only the points it needs and
names the missing one otherwise.  Conventions (scikit-learn style):

* ``__init__`` stores parameters only; validation happens in ``fit``;
  learned attributes end in ``_``; ``fit`` returns ``self``.
* ``class_scores(records)`` -> array (n_records, 5) over ``LABELS``
  ("none", "11", "12", "21", "22"): higher = more support for that class,
  non-negative, each row sums to 1 (a posterior or a calibrated probability).
* ``fault_score = 1 - class_scores[:, "none"]``: **higher = more faulty**, the
  one polarity of every detector.  :meth:`DamperDetector.predict` thresholds
  it here, in one place: below ``threshold`` the answer is "none", above it the
  best-scoring damper.
* ``remaining_fraction(records, labels)`` -> (n_records,) remaining damping of
  the damper named in ``labels`` as a fraction of c_b (1.0 for "none").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators.dofs import POINTS

__all__ = ["FAULT_LABELS", "LABELS", "DamperDetector", "Detection", "check_points",
           "check_records"]

#: Class labels, in the column order of every ``class_scores`` array.
LABELS: tuple[str, ...] = ("none", "11", "12", "21", "22")
FAULT_LABELS: tuple[str, ...] = LABELS[1:]


@dataclass(frozen=True)
class Detection:
    """A detector's verdict on one record.

    Attributes
    ----------
    damper : str
        "none", "11", "12", "21" or "22".
    remaining_fraction : float
        Estimated remaining damping of that damper, fraction of c_b (1.0 for "none").
    fault_score : float
        ``1 - P(none)``, in [0, 1]; higher = more faulty.
    scores : dict of str to float
        Per-class scores over ``LABELS`` (sum to 1).
    detector : str
        Name of the detector ("rms", "kalman", "classifier").
    """

    damper: str
    remaining_fraction: float
    fault_score: float
    scores: dict = field(default_factory=dict)
    detector: str = ""

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return {
            "damper": self.damper,
            "remaining_fraction": float(self.remaining_fraction),
            "fault_score": float(self.fault_score),
            "scores": {k: float(v) for k, v in self.scores.items()},
            "detector": self.detector,
        }


def check_records(records: Sequence[Record], points: Sequence[str] = (),
                  need_speed: bool = True) -> list[Record]:
    """Validate detector input: a sequence of records having ``points`` and a speed.

    Parameters
    ----------
    records : sequence of Record (or one Record)
        Detector input.
    points : sequence of str
        Points every record must have, e.g. ``("B11", "B12")``.
    need_speed : bool
        Require ``speed_kmh`` on every record.

    Raises
    ------
    InputDataError
        Naming the record and the missing point or speed.
    """
    if isinstance(records, Record):
        records = [records]
    records = list(records)
    if not records:
        raise InputDataError("no records given to the detector")
    for i, rec in enumerate(records):
        if not isinstance(rec, Record):
            raise InputDataError(
                f"detector input {i} is a {type(rec).__name__}, not a damperwatch Record"
            )
        missing = [p for p in points if p not in rec.channels]
        if missing:
            raise InputDataError(
                f"record {i} has no point {', '.join(missing)} (it has "
                f"{', '.join(rec.channels)}); this detector needs {', '.join(points)}"
            )
        if need_speed and rec.speed_kmh is None:
            raise InputDataError(f"record {i} has no speed; give the running speed in km/h")
        if not np.all(np.isfinite(rec.accelerations)):
            raise InputDataError(f"record {i} contains NaN or infinite accelerations")
    return records


def check_points(points: Sequence[str]) -> tuple[str, ...]:
    """Validate a detector's ``points`` parameter: distinct names from ``POINTS``.

    Parameters
    ----------
    points : sequence of str
        Measurement points, e.g. ``("B11", "B12")``.

    Returns
    -------
    tuple of str

    Raises
    ------
    ParameterError
        If the sequence is empty, repeats a point or names an unknown one.
    """
    pts = tuple(points)
    if not pts or any(p not in POINTS for p in pts) or len(set(pts)) != len(pts):
        raise ParameterError(f"points must be distinct names from {list(POINTS)}, "
                             f"got {points!r}")
    return pts


class DamperDetector(BaseEstimator):
    """Base class: subclasses implement ``fit``, ``class_scores`` and
    ``remaining_fraction``; the decision rule lives here.

    Subclasses take a ``threshold`` parameter (fault score above which a
    damper is declared failed) in their ``__init__``.
    """

    #: Short name used in reports and JSON ("rms", "kalman", "classifier").
    name: str = "detector"
    #: Attributes holding scratch of the last scoring call, left out of saved models.
    _scratch: tuple[str, ...] = ()

    def __getstate__(self) -> dict:
        """Pickled/persisted state without the scratch attributes in ``_scratch``."""
        state = super().__getstate__()
        for key in self._scratch:
            state.pop(key, None)
        return state

    def fit(self, records: Sequence[Record], y: Sequence[str] | None = None) -> DamperDetector:
        """Learn what the detector needs; returns ``self``.

        Parameters
        ----------
        records : sequence of Record
            Training (or calibration) records.
        y : sequence of str, optional
            Labels over ``LABELS``; from ``record.metadata["labels"]`` when omitted.
        """
        raise NotImplementedError

    def class_scores(self, records: Sequence[Record]) -> np.ndarray:
        """Per-class scores, shape (n_records, 5) over ``LABELS``; rows sum to 1.

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.
        """
        raise NotImplementedError

    def remaining_fraction(self, records: Sequence[Record], labels: Sequence[str]) -> np.ndarray:
        """Remaining damping fraction of the damper in ``labels`` (1.0 for "none").

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.
        labels : sequence of str
            The damper whose severity is wanted, per record.
        """
        raise NotImplementedError

    # Shared decision rule -------------------------------------------------------------

    def predict_proba(self, records: Sequence[Record]) -> np.ndarray:
        """Alias of :meth:`class_scores` (scikit-learn naming).

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.
        """
        return self.class_scores(records)

    def fault_score(self, records: Sequence[Record]) -> np.ndarray:
        """``1 - P(none)`` per record, shape (n_records,): higher = more faulty.

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.
        """
        return 1.0 - self.class_scores(records)[:, 0]

    def decision_threshold(self) -> float:
        """Fault score ``1 - P(none)`` at and above which a damper is declared failed.

        The fitted ``threshold_`` where the detector calibrates one, else its
        ``threshold`` parameter.
        """
        return float(getattr(self, "threshold_", getattr(self, "threshold", 0.5)))

    def _decide(self, scores: np.ndarray) -> np.ndarray:
        threshold = self.decision_threshold()
        if not 0.0 < threshold < 1.0:
            raise ParameterError(f"threshold must be in (0, 1), got {threshold!r}")
        best_fault = np.asarray(FAULT_LABELS)[np.argmax(scores[:, 1:], axis=1)]
        return np.where(1.0 - scores[:, 0] >= threshold, best_fault, "none").astype(object)

    def predict(self, records: Sequence[Record]) -> np.ndarray:
        """Failed damper per record: "none", "11", "12", "21" or "22", shape (n_records,).

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.
        """
        return self._decide(self.class_scores(records))

    def _scores_and_remaining(self, records: list[Record]):
        """Class scores and a function of the labels giving the remaining fractions.

        Subclasses whose evidence yields both override this to score each
        record once (:class:`~damperwatch.detectors.model_based.ModelBasedDetector`).
        """
        return self.class_scores(records), lambda labels: self.remaining_fraction(records,
                                                                                  labels)

    def detect(self, records: Sequence[Record]) -> list[Detection]:
        """Full verdicts (label, remaining fraction, scores) for each record.

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.
        """
        check_is_fitted(self)
        records = check_records(records)
        return self.verdicts(*self._scores_and_remaining(records))

    def verdicts(self, scores: np.ndarray, remaining_of) -> list[Detection]:
        """Verdicts from class scores already computed: the decision rule applied once.

        Parameters
        ----------
        scores : ndarray, shape (n_records, 5)
            Class scores over ``LABELS``.
        remaining_of : callable
            ``remaining_of(labels) -> ndarray (n_records,)``: remaining fraction of the
            damper named per record, from the same evidence.

        Returns
        -------
        list of Detection
        """
        labels = self._decide(scores)
        remaining = remaining_of(list(labels))
        return [
            Detection(str(lab), float(rem), float(1.0 - s[0]), dict(zip(LABELS, s.tolist())),
                      self.name)
            for lab, rem, s in zip(labels, remaining, scores)
        ]
