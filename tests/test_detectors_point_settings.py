"""Per-point-set track-model settings of the Kalman bank (round b2pair)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.integrate

from damperwatch.detectors.kalman import DIAGONAL, KalmanDetector
from damperwatch.detectors.point_settings import (
    AXLE_PAIR_SETTINGS,
    AXLE_PAIRS,
    CORNER_SET_SETTINGS,
    CORNER_SETS,
    DEFAULT_POINT_SETTINGS,
    GRID_SETS,
    point_set_settings,
)
from damperwatch.detectors.shaping import cross_level_filter, vertical_filter
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import POINTS, DamperState, TrackSettings, simulate
from damperwatch.simulators.track import quality_constant, vertical_psd


def test_only_the_axle_pairs_and_the_corner_sets_get_their_own_settings():
    assert AXLE_PAIRS == (("B11", "B12"), ("B21", "B22"))
    assert CORNER_SETS == (("B11", "B12", "B21", "B22"), ("B", "B11", "B12", "B21", "B22"))
    for size in range(1, len(POINTS) + 1):
        for points in itertools.combinations(POINTS, size):
            key = tuple(sorted(points))
            want = {**(AXLE_PAIR_SETTINGS if key in AXLE_PAIRS else
                       CORNER_SET_SETTINGS if key in CORNER_SETS else DEFAULT_POINT_SETTINGS),
                    "healthy_grid": key in GRID_SETS}
            assert point_set_settings(points) == want
            assert point_set_settings(points[::-1]) == want
    # Every other set keeps the settings its margin was set with; the corner sets differ
    # only in the second pass's delay (their flat and speed margins were set with it).
    assert DEFAULT_POINT_SETTINGS == {"lowpass_order": 4, "lowpass": "butterworth",
                                      "track_search": "grid", "delay_range": 0.05,
                                      "fault_tracks": False, "second_pass_delay": "search",
                                      "healthy_grid": False}
    assert CORNER_SET_SETTINGS == {**DEFAULT_POINT_SETTINGS, "second_pass_delay": "profiled"}


def test_diagonal_partner_is_the_corner_a_half_turn_away():
    # A half turn about the vertical axis maps frame point (x, y) to (-x, -y): wheelset
    # j to 3 - j and side k to 3 - k.
    for corner, partner in DIAGONAL.items():
        j, k = int(corner[0]), int(corner[1])
        assert partner == f"{3 - j}{3 - k}"
        assert DIAGONAL[partner] == corner


def _misplaced_power(order: int) -> float:
    """Level power the Butterworth-limited ORE B176 model puts where a track cut sharply at
    3 m has none (above the cut) or misses where it has all (3-4 m), relative to the
    3-4 m power of the sharp cut."""
    wc = 2 * math.pi / 3.0
    q = quality_constant(1.4e-3)

    def b2(w):
        return 1.0 / (1.0 + (w / wc) ** (2 * order))

    above = scipy.integrate.quad(lambda w: vertical_psd(w, q) * b2(w), wc, 20 * wc)[0]
    lo = 2 * math.pi / 4.0
    missing = scipy.integrate.quad(lambda w: vertical_psd(w, q) * (1 - b2(w)), lo, wc)[0]
    band = scipy.integrate.quad(lambda w: vertical_psd(w, q), lo, wc)[0]
    return (above + missing) / band


def test_order_eight_is_closer_to_the_records_sharp_cut_than_order_four():
    # The synthesis of every record holds no wavelength below 3 m (a brick wall): the
    # order-4 low-pass misplaces 37 % of the power of the 3-4 m band, order 8 20 %.
    # Independent of the filters' state spaces (integrals of the formulas).
    four, eight = _misplaced_power(4), _misplaced_power(8)
    assert 0.3 < four < 0.45
    assert eight < 0.6 * four


def _state_space_misplaced_power(kind: str, order: int = 8) -> float:
    """``_misplaced_power`` of the vertical filter's own state space (its ``psd``) against
    the ORE B176 filter cut sharply at 3 m, on a grid of wavenumbers from 2 pi / 4 m."""
    wc = 2 * math.pi / 3.0
    sigma = 1.4e-3
    shaped = vertical_filter(sigma, 3.0, order, kind)
    plain = vertical_filter(sigma)
    w = np.linspace(2 * math.pi / 4.0, 20 * wc, 20001)
    target = np.where(w <= wc, plain.psd(w), 0.0)
    band = w <= wc
    return float(np.abs(shaped.psd(w) - target).sum() / target[band].sum())


def test_the_elliptic_band_limit_is_as_sharp_as_the_cut_with_the_same_states():
    # The elliptic low-pass of order 8 misplaces about 2.4 % of the 3-4 m band's power,
    # an eighth of the Butterworth's 20 %, with the same number of states.
    butter, ellip = (_state_space_misplaced_power(k) for k in ("butterworth", "elliptic"))
    assert abs(butter - _misplaced_power(8)) < 0.01  # the state space is the formula's
    assert ellip < 0.04 and ellip < 0.2 * butter
    for make in (vertical_filter, cross_level_filter):
        a = make(1e-3, 3.0, 8, "butterworth").A.shape
        assert make(1e-3, 3.0, 8, "elliptic").A.shape == a
    # The pass band keeps the ORE B176 level to the ripple (0.05 dB: 1.2 % in power).
    w = np.linspace(0.2, 0.9 * 2 * math.pi / 3.0, 50)
    ratio = vertical_filter(1e-3, 3.0, 8, "elliptic").psd(w) / vertical_filter(1e-3).psd(w)
    assert np.all(np.abs(ratio - 1) < 0.012)


def test_an_unknown_band_limit_shape_is_refused():
    with pytest.raises(ParameterError, match="lowpass_kind"):
        vertical_filter(1e-3, 3.0, 8, "chebyshev")
    with pytest.raises(ParameterError, match="lowpass"):
        KalmanDetector(points=("B21", "B22"), lowpass="chebyshev").fit(None)


def _short(damper=None, seed=3, speed=120.0):
    track = TrackSettings(length=400.0, synthesis="gaussian", cross_level_sigma=0.5e-3)
    return simulate(speed, damper, track=track, fs=100.0, seed=seed)


@pytest.mark.parametrize("points, spelled", [
    (("B11", "B12", "B21", "B22"), {**CORNER_SET_SETTINGS, "healthy_grid": True}),
    (("B", "B11", "B12", "B21", "B22"), {**CORNER_SET_SETTINGS, "healthy_grid": True}),
    (("B", "B11", "B22"), DEFAULT_POINT_SETTINGS)])
def test_three_or_more_points_score_exactly_as_their_settings_spelled_out(points, spelled):
    """The default bank is the bank with its point set's settings spelled out: the same
    log-likelihoods, bit for bit (for every set but the corner sets, those of main
    65b9a2b; for the corner sets, with the second pass's delay profiled)."""
    recs = [_short(seed=61), _short(DamperState({"12": 0.4}), seed=62)]
    new = KalmanDetector(points=points).fit(None)
    old = KalmanDetector(points=points, **spelled).fit(None)
    np.testing.assert_array_equal(new.log_likelihood(recs), old.log_likelihood(recs))
    np.testing.assert_array_equal(new.decision_statistic(recs), old.decision_statistic(recs))
    assert new.get_params()["lowpass_order"] is None
    assert new.get_params()["second_pass_delay"] is None


@pytest.mark.parametrize("pair", [("B22", "B21"), ("B12", "B11")])
def test_an_axle_pair_runs_its_own_settings(pair):
    rec = _short(seed=63)
    new = KalmanDetector(points=pair).fit(None)
    spelled = KalmanDetector(points=pair, **AXLE_PAIR_SETTINGS).fit(None)
    np.testing.assert_array_equal(new.log_likelihood([rec]), spelled.log_likelihood([rec]))
    old = KalmanDetector(points=pair, **DEFAULT_POINT_SETTINGS).fit(None)
    assert not np.array_equal(new.log_likelihood([rec]), old.log_likelihood([rec]))


def test_a_fully_failed_rear_damper_is_not_absorbed_by_the_healthy_family():
    """Damper 21 at 0 of c_b seen by B21,B22 only: it takes away a quarter of the bogie's
    damping and half of the rear axle's, far beyond the healthy family (c_b within 10 %,
    each corner within 5 %), and it is on the measured axle, so it must be found, and as
    21.  With the settings of every other point set (order-4 low-pass, +/-5 % delay
    search, no fault tracks) this record (1 km, 120 km/h) was read as the diagonal
    damper 12 by main at 65b9a2b (no longer since the channel means are removed)."""
    track = TrackSettings(length=1000.0, synthesis="gaussian", cross_level_sigma=0.3e-3)
    failed = simulate(120.0, DamperState({"21": 0.0}), track=track, fs=100.0, seed=42)
    det = KalmanDetector(points=("B21", "B22")).fit(None)
    assert det.decision_statistic([failed])[0] > det.margin_
    assert det.predict([failed])[0] == "21"


def test_a_fully_failed_front_damper_is_found_by_the_front_pair():
    """The mirror case: damper 12 at 0 of c_b seen by B11,B12 only (the axle-pair
    settings since 25 Dec) takes half the front axle's damping and must be named 12, not
    its side partner 11 nor a rear damper; a healthy bogie on the same track is not
    failed."""
    track = TrackSettings(length=1000.0, synthesis="gaussian", cross_level_sigma=0.3e-3)
    failed = simulate(120.0, DamperState({"12": 0.0}), track=track, fs=100.0, seed=42)
    healthy = simulate(120.0, DamperState(), track=track, fs=100.0, seed=42)
    det = KalmanDetector(points=("B11", "B12")).fit(None)
    stat = det.decision_statistic([failed, healthy])
    assert stat[0] > det.margin_ >= stat[1]
    assert det.predict([failed])[0] == "12"


def test_a_bad_setting_is_refused():
    with pytest.raises(ParameterError, match="fault_tracks"):
        KalmanDetector(fault_tracks="yes").fit(None)
    with pytest.raises(ParameterError, match="lowpass_order"):
        KalmanDetector(lowpass_order=2.5).fit(None)
    with pytest.raises(ParameterError, match="lowpass_order"):
        KalmanDetector(lowpass_order=9).fit(None)
