"""What the model-based detectors (RMS references, Kalman bank) share.

Both compare a record with the 22-DOF model under the hypothesis grid of
:mod:`damperwatch.detectors.hypotheses`, need no training data, and may
calibrate their decision margin on healthy records.  This module holds their
common parameters' validation, the grid set-up, the healthy-record selection
and the margin quantile, and the *one evidence pass*: each record's evidence
(class scores and the severity it implies) is computed once per call and
nothing is cached between calls (a cache keyed on object ids would hand a
later record, whose arrays reuse a freed address, an earlier record's verdict).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.utils.validation import check_is_fitted

from damperwatch.detectors.base import LABELS, DamperDetector, check_points, check_records
from damperwatch.detectors.hypotheses import Hypothesis, hypothesis_grid
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators import BogieParameters

__all__ = ["Evidence", "ModelBasedDetector", "check_fraction", "check_positive"]


def check_positive(name: str, value: float, unit: str, allow_zero: bool = False) -> float:
    """Validate a finite positive (or non-negative) number; returns it as a float.

    Parameters
    ----------
    name : str
        Parameter name, for the message.
    value : float
        The value given.
    unit : str
        Its unit, for the message.
    allow_zero : bool
        Accept 0.

    Raises
    ------
    ParameterError
        Naming the parameter, its unit and the value given.
    """
    ok = (isinstance(value, (int, float, np.floating)) and not isinstance(value, bool)
          and math.isfinite(value) and (value >= 0 if allow_zero else value > 0))
    if not ok:
        raise ParameterError(f"{name} must be {'>=' if allow_zero else '>'} 0 {unit}, "
                             f"got {value!r}")
    return float(value)


def check_fraction(name: str, value: float, upper: float = 0.25) -> float:
    """Validate a half-width fraction in ``[0, upper)``; returns it as a float.

    Parameters
    ----------
    name : str
        Parameter name, for the message.
    value : float
        The value given.
    upper : float
        Exclusive upper bound.

    Raises
    ------
    ParameterError
    """
    if not (isinstance(value, (int, float, np.floating)) and not isinstance(value, bool)
            and 0 <= value < upper):
        raise ParameterError(f"{name} must be a fraction in [0, {upper:g}), got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Evidence:
    """The evidence of one scoring pass over a list of records.

    Attributes
    ----------
    classes : ndarray, shape (n_records, 5)
        Class scores over ``LABELS``; rows sum to 1.
    severity : callable
        ``severity(labels) -> ndarray (n_records,)``: remaining fraction of the
        damper named per record (1.0 for "none"), from the same pass.
    details : object
        Detector-specific evidence (likelihoods, profiled nuisance).
    """

    classes: np.ndarray
    severity: Callable[[list[str]], np.ndarray]
    details: object = None


class ModelBasedDetector(DamperDetector):
    """Base of the detectors that score records against the bogie model.

    Subclasses set the shared parameters in ``__init__`` (``points``,
    ``levels``, ``params``, ``tolerance``, ``mismatch``, ``margin``,
    ``false_alarm_rate``, ``threshold``), implement :meth:`_evidence`, and call
    :meth:`_validate_common` and :meth:`_set_hypotheses` in ``fit``.
    ``class_scores``, ``remaining_fraction`` and ``detect`` all go through one
    call of :meth:`_evidence`.
    """

    #: Largest accepted ``tolerance`` and ``mismatch``.
    _max_fraction: float = 0.25

    # parameters ------------------------------------------------------------------------

    def _validate_common(self) -> None:
        """Check the shared parameters (raises ParameterError naming the bad one)."""
        check_points(self.points)
        if self.params is not None and not isinstance(self.params, BogieParameters):
            raise ParameterError("params must be a BogieParameters or None")
        for name in ("tolerance", "mismatch"):
            check_fraction(name, getattr(self, name), self._max_fraction)
        if self.margin is not None and not (isinstance(self.margin, (int, float, np.floating))
                                            and math.isfinite(self.margin)):
            raise ParameterError(f"margin must be a finite number or None, got {self.margin!r}")
        if not (isinstance(self.false_alarm_rate, (int, float, np.floating))
                and 0 < self.false_alarm_rate < 1):
            raise ParameterError(f"false_alarm_rate must be in (0, 1), "
                                 f"got {self.false_alarm_rate!r}")
        if not (isinstance(self.threshold, (int, float, np.floating))
                and 0.0 < self.threshold < 1.0):
            raise ParameterError(f"threshold must be in (0, 1), got {self.threshold!r}")

    def _set_hypotheses(self) -> list[Hypothesis]:
        """Set ``points_`` and the ``hypothesis_*_`` arrays from ``levels``; returns the grid."""
        hyps = hypothesis_grid(self.levels)
        self.points_ = tuple(self.points)
        self.hypothesis_labels_ = np.array([h.label for h in hyps])
        self.hypothesis_corners_ = np.array([h.corner for h in hyps])
        self.hypothesis_levels_ = np.array([h.level for h in hyps])
        return hyps

    def _hypotheses(self) -> tuple[Hypothesis, ...]:
        return tuple(Hypothesis(str(lab), str(c), float(lev)) for lab, c, lev in
                     zip(self.hypothesis_labels_, self.hypothesis_corners_,
                         self.hypothesis_levels_))

    def _bogie(self) -> BogieParameters:
        return self.params or BogieParameters()

    # calibration -----------------------------------------------------------------------

    def _healthy_records(self, records: Sequence[Record] | None,
                         y: Sequence[str] | None) -> list[Record]:
        """The healthy ones of ``records`` (all of them without ``y``), validated."""
        if records is None or len(records) == 0:
            return []
        records = check_records(records, self.points_)
        if y is not None:
            y = list(y)
            if len(y) != len(records):
                raise InputDataError(f"{len(y)} labels for {len(records)} records")
            records = [r for r, lab in zip(records, y) if lab == "none"]
        return records

    def _margin_quantile(self, values: np.ndarray) -> float:
        """The ``1 - false_alarm_rate`` point of healthy records' fault evidence.

        Warns when there are too few records for that point to lie inside the
        sample (fewer than ``1 / false_alarm_rate``): the margin is then about the
        largest healthy value, which holds the target only on those records.
        """
        n, need = np.size(values), math.ceil(1.0 / self.false_alarm_rate - 1e-9)
        if n < need:
            warnings.warn(
                f"the decision margin is learned from {n} healthy record(s), but a "
                f"false-alarm rate of {self.false_alarm_rate:g} needs at least {need}; give "
                "more healthy records, or calibrate with damperwatch calibrate "
                "(damperwatch.detectors.calibration.calibrate), whose rule needs fewer",
                UserWarning, stacklevel=3)
        return float(np.quantile(np.asarray(values, dtype=float), 1.0 - self.false_alarm_rate,
                                 method="higher"))

    # one evidence pass -----------------------------------------------------------------

    def _evidence(self, records: list[Record]) -> Evidence:
        """Score validated records once: class scores and severity together."""
        raise NotImplementedError

    def evidence(self, records: Sequence[Record]) -> Evidence:
        """Class scores, severities and the detector's own evidence, from one pass.

        For callers that need several of them (a monitoring history row wants
        every damper's remaining fraction and likelihoods): ``class_scores``,
        ``remaining_fraction`` and ``detect`` each make a pass of their own.

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.

        Returns
        -------
        Evidence
        """
        return self._scored(records)

    def _scored(self, records: Sequence[Record]) -> Evidence:
        check_is_fitted(self)
        return self._evidence(check_records(records, self.points_))

    @staticmethod
    def _check_labels(labels: Sequence[str], n: int) -> list[str]:
        labels = list(labels)
        if len(labels) != n:
            raise InputDataError(f"{len(labels)} labels for {n} records")
        bad = [lab for lab in labels if lab not in LABELS]
        if bad:
            raise InputDataError(f"unknown damper label(s) {bad}; valid: {list(LABELS)}")
        return labels

    def class_scores(self, records: Sequence[Record]) -> np.ndarray:
        """Class scores over ``LABELS``, shape (n_records, 5); rows sum to 1.

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.
        """
        return self._scored(records).classes

    def remaining_fraction(self, records: Sequence[Record], labels: Sequence[str]) -> np.ndarray:
        """Remaining damping of the damper in ``labels``, fraction of c_b (1.0 for "none").

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.
        labels : sequence of str
            The damper whose severity is wanted, per record.

        Returns
        -------
        ndarray, shape (n_records,)
        """
        evidence = self._scored(records)
        return evidence.severity(self._check_labels(labels, evidence.classes.shape[0]))

    def _scores_and_remaining(self, records: list[Record]
                              ) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
        evidence = self._evidence(check_records(records, self.points_))
        return evidence.classes, lambda labels: evidence.severity(list(labels))
