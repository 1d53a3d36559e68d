"""Kalman-bank track-model settings that depend on the points measured.

Two points on one wheelset (B21,B22; B11,B12 mirrored) see the frame's
bounce-pitch combination and roll at that axle only.  There the healthy family's profile
is weak (changing c_b by 10 % moves the exact log-likelihood of a 2 km record
by about 150 against 15 000 with the four corners), and whatever the track
model gets wrong is taken up by the nuisance and, more, by the fault
hypotheses' extra freedom.  Two parts of the track model did that, measured on
the calibration pools (seeds 800, 801) and on seed 2200
(``analysis/axle_pair_settings.py``, ``docs/evaluation.md``, round b2pair):

* the band limit: every record's track holds no wavelength below 3 m (a sharp
  cut); a 4th-order Butterworth at 3 m still expects a third of the power at
  1.1 times the cut-off wavenumber and misses 30 % at 0.9 of it (37 % of the
  3-4 m band's power misplaced; 20 % at order 8).  At 60-80 km/h the cut-off
  (V / 3 m, 5.6-7.4 Hz) lies between the frame's bounce (4.8 Hz) and pitch
  (7.5 Hz) modes, and the pair's healthy statistic grows as the speed falls.
  An 8th-order low-pass is closer to the cut;
* the trailing wheelset's delay: with one axle measured the front wheelset's
  input reaches the points only through the frame, so the delay is weakly
  fixed and its search takes up misfit: on healthy B21,B22 records the search
  ended at its edge (+/-5.8 %) on 35 % of the records, where the speed error of
  the conditions is at most 3 %.  The search is kept to +/-3 %.

A third step takes the fault's side of the delay: the bank also runs at the
track that fits the best fault and at the one that fits its diagonal partner
(``fault_tracks``; a failed damper and the diagonally opposite one differ, seen
from one axle, only in the phase of the front/rear delay).

Both axle pairs take these settings (``AXLE_PAIRS``), each with its margin set again
on them: B21,B22 since round b2pair, B11,B12 (the same case mirrored) since 25 Dec,
adopted on fresh seeds 2811 and 2812 by a protocol written before they existed
(``analysis/output/b11b12/protocol.md``: 0/300 false alarms either way, right damper 133
of 160 against 100 with the defaults) and again, its margin set with the reference rows
in its pool, on fresh seeds 2813-2815 (``protocol2.md``: 1/540 and 0/300 false alarms,
132 of 160 right, against 2/540, 0/300 and 93 with the defaults).  The four corners
and all five points (``CORNER_SETS``) differ from the defaults only in the second
pass's delay, profiled, with their margins set again on it (``docs/evaluation.md``,
"Four corners and all five").  Every other point set keeps the settings its margin
was computed with (``DEFAULT_POINT_SETTINGS``).

A set in ``GRID_SETS`` also decides with the healthy grid
(:mod:`~damperwatch.detectors.healthy_grid`): a record near the margin is scored again
with the bank at 27 centres of the bogie's common terms, on the margin
``point_margins.GRID_POINT_SET_MARGINS`` set with it.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["AXLE_PAIRS", "AXLE_PAIR_SETTINGS", "CORNER_SETS", "CORNER_SET_SETTINGS",
           "DEFAULT_POINT_SETTINGS", "GRID_SETS", "point_set_settings"]

#: The two-point sets on one wheelset that take ``AXLE_PAIR_SETTINGS`` (sorted names).
AXLE_PAIRS: tuple[tuple[str, ...], ...] = (("B11", "B12"), ("B21", "B22"))
#: ``lowpass_order``, ``lowpass``, ``delay_range``, ``fault_tracks``, ``second_pass_delay``
#: and ``healthy_grid`` of a Kalman bank on every other set.
DEFAULT_POINT_SETTINGS: dict[str, float | bool | str] = {
    "lowpass_order": 4, "lowpass": "butterworth", "track_search": "grid",
    "delay_range": 0.05, "fault_tracks": False,
    "second_pass_delay": "search", "healthy_grid": False}
#: The same for a pair on one wheelset (``AXLE_PAIRS``).
AXLE_PAIR_SETTINGS: dict[str, float | bool | str] = {
    "lowpass_order": 8, "lowpass": "butterworth", "track_search": "grid",
    "delay_range": 0.03, "fault_tracks": True,
    "second_pass_delay": "search", "healthy_grid": False}
#: The four corners and all five points: their pools were scored with the second pass's
#: delay chosen by the profiled healthy fit (seed 801 record 80, where the search alone
#: goes astray, set both their margins before).
CORNER_SETS: tuple[tuple[str, ...], ...] = (("B11", "B12", "B21", "B22"),
                                            ("B", "B11", "B12", "B21", "B22"))
#: The settings of ``CORNER_SETS``.
CORNER_SET_SETTINGS: dict[str, float | bool | str] = {**DEFAULT_POINT_SETTINGS,
                                                      "second_pass_delay": "profiled"}
#: The sets that decide with the healthy grid by default (sorted names): the four corners
#: and all five points, each adopted on fresh seeds 2800-2803 by a protocol written before
#: they were scored (``analysis/output/grid_centred_protocol.md``, ``docs/evaluation.md``).
GRID_SETS: tuple[tuple[str, ...], ...] = (("B11", "B12", "B21", "B22"),
                                          ("B", "B11", "B12", "B21", "B22"))


def point_set_settings(points: Sequence[str]) -> dict[str, float | bool | str]:
    """``lowpass_order``, ``lowpass``, ``delay_range``, ``fault_tracks``,
    ``second_pass_delay`` and ``healthy_grid`` of the default Kalman bank.

    Parameters
    ----------
    points : sequence of str
        Point names (``POINTS``), in any order.

    Returns
    -------
    dict
        ``AXLE_PAIR_SETTINGS`` for a pair on one wheelset, ``CORNER_SET_SETTINGS`` for
        the four corners and all five points, else ``DEFAULT_POINT_SETTINGS`` (a copy),
        with ``healthy_grid`` True for a set in ``GRID_SETS``.
    """
    key = tuple(sorted(points))
    if key in AXLE_PAIRS:
        out = dict(AXLE_PAIR_SETTINGS)
    else:
        out = dict(CORNER_SET_SETTINGS if key in CORNER_SETS else DEFAULT_POINT_SETTINGS)
    out["healthy_grid"] = key in GRID_SETS
    return out
