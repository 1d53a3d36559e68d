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
100-1000 Hz, 500 m-5 km), by one rule for every set (:func:`pool_margin`): the
larger of the pool's empirical ``1 - false_alarm_rate / 2`` point
(:func:`margin_rule`) and the same point of an exponential tail fitted to the
pool's top tenth (:func:`tail_margin`), half the target rate so that conditions
wider than the simulated ones keep it.

The healthy statistic spreads 0.03-0.04 per sample where a record's own standard
error is 0.002 (5 km) to 0.008 (500 m): mostly a systematic misfit of the healthy
family, whose mean follows the record's speed and cross-level
(``analysis/point_margins_tails.py``), but whose tail sits in no one region a
record shows.  So the margin is an extreme point of
a few hundred records, and its pool decides it: with 480 records the empirical
point is the third largest, and the diagonal pair B12,B21 went from 0.0765 on
seeds 800+801 to 0.0946 with seeds 810 and 811 added.

``POINT_SET_MARGINS`` holds the result for Table 1 and the default detector
settings (``analysis/point_margins.py --table``; never an evaluation seed), set
again in the relinearised round (the bank's second linearisation pass, ``mismatch``
10 %, calibration records on a track that does not repeat): 160 healthy records of
seed 800 for every point set, 160 more of seed 801 for the four corners, all five
points and B21,B22 (``analysis/output/point_margins_2pass``).  Each entry's comment
gives its pool.  Pools of 160 are small for a 1 % target (the margin is then about
the pool's largest value; last round, four sets with such pools exceeded the target
held out until their pools grew to 640-800).  :func:`simulated_margin` computes a
margin by the same rule for any other bogie or setting.

B21,B22 alone runs its own track settings since round b2pair
(:mod:`~damperwatch.detectors.point_settings`: order-8 low-pass, +/-3 % delay search,
fault tracks); its pools of seeds 800 and 801 were scored again with them (0.0431 with
the settings of every other set, 0.0082 on those 320), and grown with seeds 810 and
811 (0.0151 on 640, held out on seed 2600: 0 of 200).  B11,B12, the mirror case, takes
them since 25 Dec (``analysis/b11b12_settings.py``, protocol
``analysis/output/b11b12/protocol.md``): with the default settings and 0.0121 from its 640
it had held out 2/200 (seed 2600) and 5/300 (seed 2810), so those 500 records joined its
pool (1140: 0.0159 with the default settings, 0.0064 with the axle pair's), and on fresh
seeds 2811 and 2812 both held 0/300 while the axle pair's settings found the right damper
in 133 of 160 faulty records against 100.  On seed 2795's reference rows (the paper's
300-line track) that margin then raised 10/540, so their 540 healthy records joined the
pool too (1680: 0.0080; ``protocol2.md``), held out on fresh seeds 2813-2815: 1/540 on nine
reference rows, 0/300 widened, right damper 132 of 160.  The other pairs were then scored
on the same 540 records (``analysis/pairs_reference_rows.py``): B,B12, B,B21, B,B22 and
B12,B22 raised 6-11 of them, so those 540 joined their pools as well (never lowering a
margin; ``analysis/output/pairs_reference_rows/protocol3.md``); held out on seed 2813's
rows they raise 0-1 of 540 each.

Every other pair, with the default settings, has a pool of 640 too since round pairs640
(seeds 801, 810 and 811 added, 160 healthy records each, to seed 800's 160): held out on
seed 2100, four of them raised 1-2 false alarms in 100 with pools of 160.  The
singles and the sets of three or more points keep their pools of 160 (seed 800) but
for B,B11,B22: of the 19 sets scored on seed 2795's reference rows it alone raised more
than 5 of the 540 (11), so those records joined its pool (700: 0.1177, never lowering a
margin; ``analysis/output/sets_reference_rows/protocol4.md``).

Held out on seed 2100 (never used to set or choose anything, ``docs/evaluation.md``):
0 of 300 healthy records raised a false alarm with the four corners, with all five
points and with B21,B22.  One calibration record of seed 801 (all five points: 0.247,
the next 0.028) shows the second pass's own failure mode: its track profile, at the
re-centred bogie, chose a delay 3 % off and a failed damper fitted there; the first
pass alone scored it -0.30.  It sets the all-five margin (0.052).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from damperwatch.exceptions import ParameterError

__all__ = ["GRID_POINT_SET_MARGINS", "MIN_EXCEEDANCES", "POINT_SET_MARGINS", "TAIL_FRACTION",
           "SimulatedMargin", "margin_rule", "point_set_key", "pool_margin", "simulated_margin",
           "table_margin", "tail_margin"]

#: Per-sample margin of the default Kalman bank (Table 1, default settings) by point set
#: (sorted point names): ``analysis/point_margins.py --table``, :func:`pool_margin` at 1 %
#: on each set's pool of healthy records (seeds given).
POINT_SET_MARGINS: dict[tuple[str, ...], float] = {
    ('B',): 0.0912,  # 160 records, seeds 800
    ('B11',): 0.0904,  # 160 records, seeds 800
    ('B12',): 0.0928,  # 160 records, seeds 800
    ('B21',): 0.0400,  # 160 records, seeds 800
    ('B22',): 0.0387,  # 160 records, seeds 800
    ('B', 'B11'): 0.0883,  # 640 records, seeds 800, 801, 810, 811
    ('B', 'B12'): 0.0856,  # 1180 records, seeds 800, 801, 810, 811, 2795
    ('B', 'B21'): 0.0868,  # 1180 records, seeds 800, 801, 810, 811, 2795
    ('B', 'B22'): 0.0905,  # 1180 records, seeds 800, 801, 810, 811, 2795
    ('B11', 'B12'): 0.0080,  # 1680 records, seeds 800, 801, 810, 811, 2600, 2795, 2810 (axle pair)
    ('B11', 'B21'): 0.0503,  # 640 records, seeds 800, 801, 810, 811
    ('B11', 'B22'): 0.0858,  # 640 records, seeds 800, 801, 810, 811
    ('B12', 'B21'): 0.0800,  # 640 records, seeds 800, 801, 810, 811
    ('B12', 'B22'): 0.0553,  # 1180 records, seeds 800, 801, 810, 811, 2795
    ('B21', 'B22'): 0.0151,  # 640 records, seeds 800, 801, 810, 811 (round b2pair: point_settings)
    ('B', 'B11', 'B12'): 0.0075,  # 160 records, seeds 800
    ('B', 'B11', 'B21'): 0.0234,  # 160 records, seeds 800
    ('B', 'B11', 'B22'): 0.1177,  # 700 records, seeds 800, 2795
    ('B', 'B12', 'B21'): 0.1078,  # 160 records, seeds 800
    ('B', 'B12', 'B22'): 0.0233,  # 160 records, seeds 800
    ('B', 'B21', 'B22'): 0.0118,  # 160 records, seeds 800
    ('B11', 'B12', 'B21'): 0.0196,  # 160 records, seeds 800
    ('B11', 'B12', 'B22'): 0.0215,  # 160 records, seeds 800
    ('B11', 'B21', 'B22'): 0.0329,  # 160 records, seeds 800
    ('B12', 'B21', 'B22'): 0.0443,  # 160 records, seeds 800
    ('B', 'B11', 'B12', 'B21'): 0.0262,  # 160 records, seeds 800
    ('B', 'B11', 'B12', 'B22'): 0.0319,  # 160 records, seeds 800
    ('B', 'B11', 'B21', 'B22'): 0.0505,  # 160 records, seeds 800
    ('B', 'B12', 'B21', 'B22'): 0.0301,  # 160 records, seeds 800
    # The corner sets (second_pass_delay "profiled"); KalmanDetector(speed_margin=True)
    # decides on their speed margins (speed_margins.SPEED_MARGINS) instead.
    ('B11', 'B12', 'B21', 'B22'): 0.0145,  # 640 records, seeds 800, 801, 810, 811
    ('B', 'B11', 'B12', 'B21', 'B22'): 0.0190,  # 640 records, seeds 800, 801, 810, 811
}
#: The same for a bank deciding with the healthy grid
#: (:mod:`~damperwatch.detectors.healthy_grid`): :func:`pool_margin` of the pool with each
#: record inside ``GRID_GATE`` scored by the grid with its refining passes
#: (``analysis/grid_jb.py --report``; the 27 centres alone gave 0.0101 and 0.0134,
#: ``analysis/grid_centred_pool.py``).
GRID_POINT_SET_MARGINS: dict[tuple[str, ...], float] = {
    ('B11', 'B12', 'B21', 'B22'): 0.0099,  # 640 records, seeds 800, 801, 810, 811
    ('B', 'B11', 'B12', 'B21', 'B22'): 0.0129,  # 640 records, seeds 800, 801, 810, 811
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


#: Share of a pool's largest statistics that :func:`tail_margin` fits its tail to.
TAIL_FRACTION = 0.1
#: Fewest values above the tail threshold for :func:`tail_margin` to fit a tail.
MIN_EXCEEDANCES = 10


def tail_margin(statistic: np.ndarray, false_alarm_rate: float = 0.01,
                tail_fraction: float = TAIL_FRACTION) -> float:
    """The ``1 - false_alarm_rate / 2`` point from an exponential fit to the pool's tail.

    Peaks over a threshold: above ``u``, the ``1 - tail_fraction`` point of the
    pool, the excesses ``s - u`` are taken as exponential (a generalised Pareto
    tail of shape 0, the tail of a sum of many small log-likelihood terms), with
    the mean excess ``beta`` as its scale, so that

        q = u + beta * log(tail share / (false_alarm_rate / 2)).

    Every value of the tail sets ``q``, not only the few largest, so ``q`` moves
    far less from one pool to another than the empirical point of
    :func:`margin_rule` (with 480 records, the third largest); where the tail is
    lighter than exponential (a fitted Pareto shape below 0, as in the pairs of
    ``analysis/output/point_margins_tails.json``) it errs high.

    Parameters
    ----------
    statistic : ndarray, shape (n_records,)
        Healthy records' decision statistics [log-likelihood per sample].
    false_alarm_rate : float
        Target rate, in (0, 1).
    tail_fraction : float
        Share of the pool above the threshold, in (0, 1).

    Returns
    -------
    float
        The estimate; the empirical point (:func:`margin_rule`) where the rate
        asks for a point inside the bulk (``false_alarm_rate / 2`` at least the
        tail share).

    Raises
    ------
    ParameterError
        For an empty or non-finite statistic, a rate or tail fraction outside
        (0, 1), or fewer than ``MIN_EXCEEDANCES`` values above the threshold.
    """
    s = np.asarray(statistic, dtype=float)
    empirical = margin_rule(s, false_alarm_rate)  # validates the statistic and the rate
    if not 0 < tail_fraction < 1:
        raise ParameterError(f"tail_fraction must be in (0, 1), got {tail_fraction!r}")
    u = float(np.quantile(s, 1.0 - tail_fraction))
    excess = s[s > u] - u
    if excess.size < MIN_EXCEEDANCES:
        raise ParameterError(
            f"a tail fit needs at least {MIN_EXCEEDANCES} healthy statistics above its "
            f"threshold, got {excess.size} of {s.size}; give at least "
            f"{math.ceil(MIN_EXCEEDANCES / tail_fraction)} records")
    share = excess.size / s.size
    if false_alarm_rate / 2 >= share:
        return empirical
    return u + float(excess.mean()) * math.log(share / (false_alarm_rate / 2))


def pool_margin(statistic: np.ndarray, false_alarm_rate: float = 0.01) -> float:
    """The margin of a point set from its pool of simulated healthy statistics.

    The larger of the empirical ``1 - false_alarm_rate / 2`` point
    (:func:`margin_rule`) and the exponential-tail estimate of the same point
    (:func:`tail_margin`): the tail fit uses the pool's whole top tenth, where
    the empirical point of 480 records is their third largest, and the
    empirical point guards against a tail heavier than exponential.  A pool with fewer than
    ``MIN_EXCEEDANCES / TAIL_FRACTION`` records has no tail to fit: its empirical
    point (the largest value).  The one rule of every point set in
    ``POINT_SET_MARGINS`` and of :func:`simulated_margin`.

    Parameters
    ----------
    statistic : ndarray, shape (n_records,)
        Healthy records' decision statistics [log-likelihood per sample].
    false_alarm_rate : float
        Target rate, in (0, 1).

    Returns
    -------
    float
        Log-likelihood per sample.

    Raises
    ------
    ParameterError
        For an empty or non-finite statistic, or a rate outside (0, 1).
    """
    empirical = margin_rule(statistic, false_alarm_rate)
    if np.size(statistic) * TAIL_FRACTION < MIN_EXCEEDANCES:
        return empirical
    try:
        return max(empirical, tail_margin(statistic, false_alarm_rate))
    except ParameterError:  # ties at the threshold leave too few excesses: no tail to fit
        return empirical


def table_margin(points: Sequence[str], healthy_grid: bool = False) -> float | None:
    """``POINT_SET_MARGINS`` of a point set, None when it is not in the table.

    Parameters
    ----------
    points : sequence of str
        Point names, in any order.
    healthy_grid : bool
        The margin for a bank deciding with the healthy grid: the set's
        ``GRID_POINT_SET_MARGINS`` entry, None when it has none.
    """
    table = GRID_POINT_SET_MARGINS if healthy_grid else POINT_SET_MARGINS
    return table.get(point_set_key(points))


@dataclass(frozen=True)
class SimulatedMargin:
    """A margin set on simulated healthy records.

    Attributes
    ----------
    margin : float
        Log-likelihood per sample (:func:`pool_margin`).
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
    ``detector`` at zero margin; :func:`pool_margin` gives the margin (the
    rule of ``POINT_SET_MARGINS``).  About half a second per record per point set.

    Parameters
    ----------
    detector : KalmanDetector
        Unfitted or fitted; its parameters (points, levels, tolerances...) are
        used, and it is not changed.
    n_records : int
        Healthy records to simulate, >= 1: at least
        ``MIN_EXCEEDANCES / TAIL_FRACTION`` (100) for the rule to fit a tail
        rather than take the largest value; the table's pools hold 160-800.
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
    return SimulatedMargin(margin=pool_margin(stat, rate), statistic=stat,
                           n_records=len(records), seed=int(seed))

