"""The Kalman bank's margin as a function of the running speed.

A healthy record's decision statistic (the best fault's lead over the healthy
bogie, per sample, less three standard errors) is not one distribution: on the
four corners' calibration pool its median is about -0.02 at 60 km/h and -0.5
at 130-160 km/h, and its spread grows with it (``docs/evaluation.md``,
"A margin that follows the speed").  Below about 80 km/h the track excites
nothing above V / 3 m, not the frame's roll and pitch, and a fault's lead and a
healthy record's misfit are both small; at speed both are large.  One flat
margin is then set by the slow records and wastes the fast ones, where a
failed damper at 0.8 of c_b leads by 0.05-0.5 and healthy records stay below
-0.1.

So the statistic is standardised by speed before its margin is set: at knots
every 10 km/h the healthy pool's median ``location`` and its upper spread
``spread`` (the 0.9 quantile less the median) of the records nearest that knot,
linear in between and held beyond the ends, and ``z``, the pool rule
(:func:`~damperwatch.detectors.point_margins.pool_margin`) on the standardised
statistic ``(s - location(V)) / spread(V)``.  A record at speed V is declared
faulty when its statistic exceeds ``location(V) + z spread(V)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from damperwatch.detectors.point_margins import point_set_key, pool_margin
from damperwatch.exceptions import ParameterError

__all__ = ["MIN_PER_KNOT", "SPEED_KNOTS_KMH", "SPEED_MARGINS", "SPREAD_QUANTILE",
           "SpeedMargin", "speed_margin", "table_speed_margin"]

#: Knots of the location and spread [km/h]: the calibration pools' 60-160 km/h.
SPEED_KNOTS_KMH: tuple[float, ...] = tuple(float(v) for v in range(60, 161, 10))
#: Upper quantile whose distance from the median is a knot's spread.
SPREAD_QUANTILE = 0.9
#: Fewest healthy records nearest a knot.
MIN_PER_KNOT = 20


@dataclass(frozen=True)
class SpeedMargin:
    """A margin that follows the running speed.

    Attributes
    ----------
    speeds : ndarray, shape (k,)
        Knots [km/h], increasing.
    location : ndarray, shape (k,)
        Healthy statistic's median at each knot [log-likelihood per sample].
    spread : ndarray, shape (k,)
        Its ``SPREAD_QUANTILE`` point less the median, > 0 [per sample].
    z : float
        Margin of the standardised statistic (dimensionless).
    """

    speeds: np.ndarray
    location: np.ndarray
    spread: np.ndarray
    z: float

    def standardise(self, statistic: np.ndarray, speed_kmh: np.ndarray) -> np.ndarray:
        """``(statistic - location(V)) / spread(V)``, each shape (n,)."""
        v = np.asarray(speed_kmh, dtype=float)
        return ((np.asarray(statistic, dtype=float) - np.interp(v, self.speeds, self.location))
                / np.interp(v, self.speeds, self.spread))

    def __call__(self, speed_kmh: np.ndarray | float) -> np.ndarray:
        """The margin at ``speed_kmh`` [km/h] (held at the end knots beyond them).

        Returns
        -------
        ndarray, the shape of ``speed_kmh``
            Log-likelihood per sample.
        """
        v = np.asarray(speed_kmh, dtype=float)
        return (np.interp(v, self.speeds, self.location)
                + self.z * np.interp(v, self.speeds, self.spread))


def speed_margin(statistic: np.ndarray, speed_kmh: np.ndarray,
                 knots: Sequence[float] = SPEED_KNOTS_KMH,
                 false_alarm_rate: float = 0.01) -> SpeedMargin:
    """Set a speed-dependent margin on a pool of healthy decision statistics.

    Parameters
    ----------
    statistic : ndarray, shape (n_records,)
        Healthy records' decision statistics [log-likelihood per sample].
    speed_kmh : ndarray, shape (n_records,)
        The speed each record was scored at [km/h].
    knots : sequence of float
        Increasing speeds [km/h]; each record belongs to its nearest knot.
    false_alarm_rate : float
        Target rate, in (0, 1).

    Returns
    -------
    SpeedMargin

    Raises
    ------
    ParameterError
        For statistics and speeds of different lengths, non-finite values, knots
        not increasing, fewer than ``MIN_PER_KNOT`` records nearest a knot, or a
        knot whose records do not spread.
    """
    s = np.asarray(statistic, dtype=float)
    v = np.asarray(speed_kmh, dtype=float)
    k = np.asarray(knots, dtype=float)
    if s.shape != v.shape or s.ndim != 1:
        raise ParameterError(f"statistic and speed_kmh must be 1-D and of one length, got "
                             f"shapes {s.shape} and {v.shape}")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(v))):
        raise ParameterError("statistic and speed_kmh must be finite")
    if k.ndim != 1 or k.size < 2 or np.any(np.diff(k) <= 0):
        raise ParameterError(f"knots must be at least two increasing speeds, got {knots!r}")
    nearest = np.argmin(np.abs(v[:, None] - k[None, :]), axis=1)
    location, spread = np.empty(k.size), np.empty(k.size)
    for j in range(k.size):
        part = s[nearest == j]
        if part.size < MIN_PER_KNOT:
            raise ParameterError(
                f"{part.size} healthy records lie nearest the knot at {k[j]:g} km/h; a "
                f"speed margin needs at least {MIN_PER_KNOT} per knot: give more records "
                "or fewer knots")
        location[j] = np.median(part)
        spread[j] = np.quantile(part, SPREAD_QUANTILE) - location[j]
        if not spread[j] > 0:
            raise ParameterError(f"the healthy records nearest {k[j]:g} km/h do not spread "
                                 "(equal statistics); give records of other conditions")
    curve = SpeedMargin(speeds=k, location=location, spread=spread, z=0.0)
    z = pool_margin(curve.standardise(s, v), false_alarm_rate)
    return SpeedMargin(speeds=k, location=location, spread=spread, z=z)


#: Speed margins of the default Kalman bank (Table 1, default settings) by point set:
#: ``analysis/speed_margins.py --table`` on each set's healthy calibration pool.
SPEED_MARGINS: dict[tuple[str, ...], SpeedMargin] = {}


def table_speed_margin(points: Sequence[str]) -> SpeedMargin | None:
    """``SPEED_MARGINS`` of a point set, None when it has none.

    Parameters
    ----------
    points : sequence of str
        Point names, in any order.
    """
    return SPEED_MARGINS.get(point_set_key(points))
