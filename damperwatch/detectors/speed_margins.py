"""The Kalman bank's margin as a function of the running speed.

A healthy record's decision statistic (the best fault's lead over the healthy
bogie, per sample, less three standard errors) is not one distribution: on the
four corners' calibration pool its median is about -0.02 at 60 km/h and -0.5
at 130-160 km/h, and its spread grows with it (``docs/evaluation.md``,
"Four corners and all five").  Below about 80 km/h the track excites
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

Opt-in (``KalmanDetector(speed_margin=True)``).  Held out on the calibration family
it keeps the false-alarm target and finds far more 20 % losses, but its margins
sit where the family's healthy records end, well below the flat margin at speed
and just above the healthy records at 70-90 km/h: beyond the family (5 % sensor
noise, per-corner tolerances of 10 %, parameters 15 % off, track sigma 0.5-3.5 mm)
healthy records cross it several times as often as they cross the flat margin:
26 against 4 of 500 on the four corners (``docs/evaluation.md``, "Four corners and
all five").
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
        """The standardised statistic ``(statistic - location(V)) / spread(V)``.

        Parameters
        ----------
        statistic : ndarray, shape (n,)
            Decision statistics [log-likelihood per sample].
        speed_kmh : ndarray, shape (n,)
            The speed each was scored at [km/h].

        Returns
        -------
        ndarray, shape (n,)
            Dimensionless.
        """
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
#: ``analysis/speed_margins.py --table`` on each set's healthy calibration pool (stored
#: with statistics and speeds in ``analysis/output/point_margins_2pass/
#: corners_profiled_seed*.json``), the widened hard conditions, ``second_pass_delay``
#: "profiled" (:mod:`~damperwatch.detectors.point_settings`).
SPEED_MARGINS: dict[tuple[str, ...], SpeedMargin] = {
    ("B11", "B12", "B21", "B22"): SpeedMargin(  # 640 records, seeds 800, 801, 810, 811
        speeds=np.array(SPEED_KNOTS_KMH),
        location=np.array([-0.016648, -0.029164, -0.091192, -0.161717, -0.288199, -0.419906,
                           -0.511228, -0.595398, -0.569749, -0.535068, -0.545418]),
        spread=np.array([0.015118, 0.018617, 0.055272, 0.082739, 0.138132, 0.189609,
                         0.228676, 0.229448, 0.277721, 0.24999, 0.258701]),
        z=1.7864),
    ("B", "B11", "B12", "B21", "B22"): SpeedMargin(  # 640 records, seeds 800, 801, 810, 811
        speeds=np.array(SPEED_KNOTS_KMH),
        location=np.array([-0.017661, -0.028896, -0.112133, -0.195371, -0.364111, -0.500653,
                           -0.629089, -0.728022, -0.707304, -0.692559, -0.691134]),
        spread=np.array([0.016861, 0.019113, 0.069806, 0.106183, 0.189328, 0.215323,
                         0.272845, 0.307202, 0.328602, 0.33122, 0.30028]),
        z=1.8424),
}


def table_speed_margin(points: Sequence[str]) -> SpeedMargin | None:
    """``SPEED_MARGINS`` of a point set, None when it has none.

    Parameters
    ----------
    points : sequence of str
        Point names, in any order.
    """
    return SPEED_MARGINS.get(point_set_key(points))
