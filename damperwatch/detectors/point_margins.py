"""The Kalman bank's decision margin for the points it is given, from simulated healthy bogies.

How far a healthy bogie's best "failed damper" hypothesis can beat "healthy"
depends on what is measured.  With the four corner points the healthy family
(tolerances, bogie mismatch, track and sensor profile) explains a healthy
record to within a few thousandths of a nat per sample; with two points, and
especially with the centre point B, the fault hypotheses' extra freedom fits
the unmodelled part of a healthy record as often as not, and the lead of the
best fault is systematically larger.  One margin by the number of points does
not hold the false-alarm rate for every set (``docs/evaluation.md``).

So the margin is set per point set, from the detector's own decision statistic
(:meth:`~damperwatch.detectors.kalman.KalmanDetector.decision_statistic`) on
healthy records simulated under the hard conditions
(:func:`~damperwatch.datasets.conditions.widened_specs`: every parameter off
the model, tolerances, cross-level from none to 1 mm, a speed known to 3 %,
100-1000 Hz, 500 m-5 km).  The rule (:func:`margin_rule`): the
``1 - false_alarm_rate / 2`` point of the simulated statistic (with 160
records and a 1 % target, their largest value), half the target rate so that
conditions wider than the simulated ones keep it.

``POINT_SET_MARGINS`` holds the result for Table 1 and the default detector
settings (``analysis/point_margins.py --table``: 160 healthy records of seed
800 for every point set, 320 more of seed 801 for the ten pairs and the four
corner points; never an evaluation seed), set on the statistic of the bank with
Van Loan's process noise (:mod:`damperwatch.detectors.discretise`; the margins
of the earlier ``Q = P - F P F'`` differed by at most 9e-4 per sample);
:func:`simulated_margin` computes it for any other bogie or setting.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from damperwatch.exceptions import ParameterError

__all__ = ["POINT_SET_MARGINS", "SimulatedMargin", "margin_rule", "point_set_key",
           "simulated_margin", "table_margin"]

#: Per-sample margin of the default Kalman bank (Table 1, default settings) by point set
#: (sorted point names): ``analysis/point_margins.py --table``, :func:`margin_rule` at 1 %.
POINT_SET_MARGINS: dict[tuple[str, ...], float] = {
    ('B',): 0.0810,  # 160 records
    ('B11',): 0.1062,  # 160 records
    ('B12',): 0.1044,  # 160 records
    ('B21',): 0.0443,  # 160 records
    ('B22',): 0.0439,  # 160 records
    ('B', 'B11'): 0.0792,  # 480 records
    ('B', 'B12'): 0.0695,  # 480 records
    ('B', 'B21'): 0.0733,  # 480 records
    ('B', 'B22'): 0.0648,  # 480 records
    ('B11', 'B12'): 0.0141,  # 480 records
    ('B11', 'B21'): 0.0386,  # 480 records
    ('B11', 'B22'): 0.0842,  # 480 records
    ('B12', 'B21'): 0.0765,  # 480 records
    ('B12', 'B22'): 0.0395,  # 480 records
    ('B21', 'B22'): 0.0318,  # 480 records
    ('B', 'B11', 'B12'): 0.0187,  # 160 records
    ('B', 'B11', 'B21'): 0.1081,  # 160 records
    ('B', 'B11', 'B22'): 0.0840,  # 160 records
    ('B', 'B12', 'B21'): 0.0745,  # 160 records
    ('B', 'B12', 'B22'): 0.1547,  # 160 records
    ('B', 'B21', 'B22'): 0.0443,  # 160 records
    ('B11', 'B12', 'B21'): 0.0696,  # 160 records
    ('B11', 'B12', 'B22'): 0.1164,  # 160 records
    ('B11', 'B21', 'B22'): 0.0818,  # 160 records
    ('B12', 'B21', 'B22'): 0.0807,  # 160 records
    ('B', 'B11', 'B12', 'B21'): 0.1505,  # 160 records
    ('B', 'B11', 'B12', 'B22'): 0.2112,  # 160 records
    ('B', 'B11', 'B21', 'B22'): 0.1437,  # 160 records
    ('B', 'B12', 'B21', 'B22'): 0.1474,  # 160 records
    ('B11', 'B12', 'B21', 'B22'): 0.0344,  # 480 records
    ('B', 'B11', 'B12', 'B21', 'B22'): 0.0840,  # 160 records
}


def point_set_key(points: Sequence[str]) -> tuple[str, ...]:
    """The order-free key of a point set: its sorted names.

    Parameters
    ----------
    points : sequence of str
        Point names (``POINTS``).
    """
    return tuple(sorted(points))


def margin_rule(statistic: np.ndarray, false_alarm_rate: float = 0.01) -> float:
    """The margin for a false-alarm target from healthy records' decision statistics.

    Parameters
    ----------
    statistic : ndarray, shape (n_records,)
        :meth:`~damperwatch.detectors.kalman.KalmanDetector.decision_statistic`
        of healthy records [log-likelihood per sample].
    false_alarm_rate : float
        Target rate, in (0, 1).

    Returns
    -------
    float
        The ``1 - false_alarm_rate / 2`` point (``method="higher"``): the largest
        value when there are fewer than ``2 / false_alarm_rate`` records.

    Raises
    ------
    ParameterError
        For an empty or non-finite statistic, or a rate outside (0, 1).
    """
    s = np.asarray(statistic, dtype=float)
    if s.size == 0 or not np.all(np.isfinite(s)):
        raise ParameterError("the margin needs the finite decision statistic of at least "
                             "one healthy record")
    if not 0 < false_alarm_rate < 1:
        raise ParameterError(f"false_alarm_rate must be in (0, 1), got {false_alarm_rate!r}")
    return float(np.quantile(s, 1.0 - false_alarm_rate / 2, method="higher"))


def table_margin(points: Sequence[str]) -> float | None:
    """``POINT_SET_MARGINS`` of a point set, None when it is not in the table.

    Parameters
    ----------
    points : sequence of str
        Point names, in any order.
    """
    return POINT_SET_MARGINS.get(point_set_key(points))


@dataclass(frozen=True)
class SimulatedMargin:
    """A margin set on simulated healthy records.

    Attributes
    ----------
    margin : float
        Log-likelihood per sample (:func:`margin_rule`).
    statistic : ndarray, shape (n_records,)
        The healthy records' decision statistics.
    n_records : int
    seed : int
    """

    margin: float
    statistic: np.ndarray
    n_records: int
    seed: int


def simulated_margin(detector, n_records: int = 160, seed: int = 800,
                     false_alarm_rate: float | None = None) -> SimulatedMargin:
    """Set a Kalman bank's margin on healthy bogies simulated under the hard conditions.

    The records are drawn around the detector's own bogie (``detector.params``,
    Table 1 if None) by :func:`~damperwatch.datasets.conditions.widened_specs`
    (about a quarter in each (fs, length) of ``WIDENED_FORMATS``), scored by
    ``detector`` at zero margin; :func:`margin_rule` gives the margin.  About
    half a second per record per point set.

    Parameters
    ----------
    detector : KalmanDetector
        Unfitted or fitted; its parameters (points, levels, tolerances...) are
        used, and it is not changed.
    n_records : int
        Healthy records to simulate, >= 1 (at least ``2 / false_alarm_rate``
        for the rule to be a quantile rather than the largest value).
    seed : int
        Seed of the records.
    false_alarm_rate : float, optional
        Target; the detector's ``false_alarm_rate`` by default.

    Returns
    -------
    SimulatedMargin
        Set ``detector.set_params(margin=result.margin)`` to use it.
    """
    from sklearn.base import clone

    from damperwatch.datasets.conditions import widened_specs
    from damperwatch.datasets.generate import record_for

    if not (isinstance(n_records, (int, np.integer)) and n_records >= 1):
        raise ParameterError(f"n_records must be a positive integer, got {n_records!r}")
    rate = detector.false_alarm_rate if false_alarm_rate is None else false_alarm_rate
    changes = {} if detector.params is None else {"params": detector.params}
    specs = widened_specs(int(n_records), 0, int(seed), **changes)
    records = [record_for(s, i) for s in specs for i in range(s.n_records)]
    probe = clone(detector).set_params(margin=0.0).fit(None)
    stat = probe.decision_statistic(records)
    return SimulatedMargin(margin=margin_rule(stat, rate), statistic=stat,
                           n_records=len(records), seed=int(seed))

