"""A margin that follows the running speed: the standardisation, its false-alarm rate per
speed, and the Kalman bank's use of it."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from damperwatch.detectors import speed_margins
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import point_set_key, pool_margin
from damperwatch.detectors.speed_margins import (
    MIN_PER_KNOT,
    SPEED_KNOTS_KMH,
    SPREAD_QUANTILE,
    SpeedMargin,
    speed_margin,
    table_speed_margin,
)
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import TrackSettings, simulate

KNOTS = (60.0, 100.0, 160.0)


def _pool(n: int, loc, spread, seed: int):
    """``n`` statistics at speeds uniform over 60-160 km/h, ``loc(V) + spread(V) e``
    (``loc``, ``spread`` linear between ``KNOTS``), e a standard exponential less its
    median: a healthy statistic whose location and spread fall with speed, as the
    Kalman bank's do."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(60.0, 160.0, n)
    e = rng.exponential(size=n) - np.log(2)
    return np.interp(v, KNOTS, loc) + np.interp(v, KNOTS, spread) * e, v


def test_location_and_spread_are_each_knots_median_and_upper_spread():
    # 21 values per knot, evenly spaced: median loc + 0.5 w, 0.9 point loc + 0.9 w.
    u = np.linspace(0.0, 1.0, 21)
    loc, width = np.array([-0.02, -0.1, -0.5]), np.array([0.01, 0.1, 0.4])
    s = np.concatenate([lo + w * u for lo, w in zip(loc, width)])
    v = np.repeat(KNOTS, u.size)
    assert SPREAD_QUANTILE == 0.9 and MIN_PER_KNOT <= u.size
    curve = speed_margin(s, v, knots=KNOTS)
    np.testing.assert_allclose(curve.location, loc + 0.5 * width, rtol=1e-12)
    np.testing.assert_allclose(curve.spread, 0.4 * width, rtol=1e-12)
    z = (s - np.repeat(curve.location, u.size)) / np.repeat(curve.spread, u.size)
    assert curve.z == pool_margin(z)


def test_margin_is_linear_between_knots_and_held_beyond_them():
    c = SpeedMargin(speeds=np.array(KNOTS), location=np.array([-0.01, -0.1, -0.4]),
                    spread=np.array([0.01, 0.05, 0.2]), z=2.0)
    np.testing.assert_allclose(c(np.array(KNOTS)), [0.01, 0.0, 0.0])
    # Half way from 60 to 100 km/h: location -0.055, spread 0.03.
    assert c(80.0) == pytest.approx(-0.055 + 2 * 0.03)
    assert c(40.0) == c(60.0) and c(200.0) == c(160.0)
    assert c.standardise(np.array([c(80.0)]), np.array([80.0]))[0] == pytest.approx(2.0)


def test_false_alarms_hold_at_every_speed_where_a_flat_margin_does_not():
    loc, spread = (-0.02, -0.15, -0.5), (0.01, 0.05, 0.2)
    s, v = _pool(4000, loc, spread, seed=1)
    curve = speed_margin(s, v)  # knots every 10 km/h, about 360 records each
    flat = pool_margin(s)
    fresh, fv = _pool(100_000, loc, spread, seed=2)
    flat_rates = []
    for k in SPEED_KNOTS_KMH:
        near = np.abs(fv - k) <= 5
        rate = np.mean(fresh[near] > curve(fv[near]))
        assert 0.001 < rate < 0.01, (k, rate)
        flat_rates.append(np.mean(fresh[near] > flat))
    # One flat margin for the pool is set by the fast records' wider spread: more than
    # 1 % of false alarms at the top speeds, next to none at the slow ones, where a fault
    # must then lead by more than it needs.
    assert max(flat_rates) > 0.01 and min(flat_rates) < 0.0005


def test_speed_margin_refuses_thin_knots_and_mismatched_input():
    s, v = _pool(3 * (MIN_PER_KNOT - 1), (0, 0, 0), (1, 1, 1), seed=3)
    v = np.repeat(KNOTS, MIN_PER_KNOT - 1)
    with pytest.raises(ParameterError, match="at least 20 per knot"):
        speed_margin(s, v, knots=KNOTS)
    with pytest.raises(ParameterError, match="one length"):
        speed_margin(s, v[:-1], knots=KNOTS)
    with pytest.raises(ParameterError, match="increasing"):
        speed_margin(s, v, knots=(100.0, 60.0))
    with pytest.raises(ParameterError, match="finite"):
        speed_margin(np.append(s, np.nan), np.append(v, 60.0), knots=KNOTS)


def test_every_tabled_speed_margin_is_the_rule_on_its_stored_pool():
    # The table replays speed_margin on the stored calibration statistics and speeds
    # (analysis/speed_margins.py --write-pools): 640 records, 160 of each seed.
    pools = sorted((Path(__file__).resolve().parents[1] / "analysis" / "output"
                    / "point_margins_2pass").glob("corners_profiled_seed*.json"))
    files = [json.loads(p.read_text()) for p in pools]
    assert [f["seed"] for f in files] == [800, 801, 810, 811]
    assert speed_margins.SPEED_MARGINS
    for key, tabled in speed_margins.SPEED_MARGINS.items():
        sets = [f["sets"][",".join(key)] for f in files]
        s = np.concatenate([x["statistic"] for x in sets])
        v = np.concatenate([x["speed_kmh"] for x in sets])
        assert s.size == v.size == 640
        again = speed_margin(s, v)
        np.testing.assert_array_equal(tabled.speeds, again.speeds)
        np.testing.assert_allclose(tabled.location, again.location, rtol=0, atol=1e-6)
        np.testing.assert_allclose(tabled.spread, again.spread, rtol=0, atol=1e-6)
        assert tabled.z == pytest.approx(again.z, abs=5e-5), key


@pytest.fixture(scope="module")
def record():
    track = TrackSettings(length=400.0, synthesis="gaussian", cross_level_sigma=0.5e-3)
    rec = simulate(90.0, track=track, fs=100.0, seed=7)
    acc = rec.accelerations
    noise = 0.02 * np.random.default_rng(7).standard_normal(acc.shape)
    return dataclasses.replace(rec, accelerations=acc + noise)


def test_detector_uses_its_sets_speed_margin_if_asked_and_no_margin_is_given(
        monkeypatch, record):
    points = ("B11", "B12", "B21", "B22")
    high = SpeedMargin(speeds=np.array(KNOTS), location=np.array([5.0, 5.0, 5.0]),
                       spread=np.array([1.0, 2.0, 3.0]), z=1.0)
    monkeypatch.setitem(speed_margins.SPEED_MARGINS, point_set_key(points), high)
    assert table_speed_margin(points[::-1]) is high
    # Opt-in: the flat margin by default.
    assert KalmanDetector(points=points).fit(None).margin_curve_ is None
    # (The speed margins were set without the healthy grid.)
    det = KalmanDetector(points=points, speed_margin=True, healthy_grid=False).fit(None)
    assert det.margin_curve_ is high
    # 90 km/h, three quarters of the way from 60 to 100 km/h: location 5, spread 1.75.
    assert det.decision_margin([record])[0] == pytest.approx(5.0 + 1.75)
    given = KalmanDetector(points=points, margin=0.01, speed_margin=True,
                           healthy_grid=False).fit(None)
    assert given.margin_curve_ is None and given.decision_margin([record])[0] == 0.01
    # The verdict follows the margin in use: none above a margin of 6.75 per sample, a
    # failed damper (whatever it is) with one far below the statistic.
    stat = det.decision_statistic([record])[0]
    assert det.detect([record])[0].damper == "none"
    low = dataclasses.replace(high, location=np.full(3, stat - 10.0))
    monkeypatch.setitem(speed_margins.SPEED_MARGINS, point_set_key(points), low)
    assert KalmanDetector(points=points, speed_margin=True, healthy_grid=False).fit(
        None).detect([record])[0].damper != "none"
