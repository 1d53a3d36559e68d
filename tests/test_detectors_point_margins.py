"""The Kalman bank's margin follows the points it is given."""

import itertools

import numpy as np
import pytest

from damperwatch.detectors.kalman import DEFAULT_MARGINS, KalmanDetector
from damperwatch.detectors.point_margins import (
    POINT_SET_MARGINS,
    margin_rule,
    point_set_key,
    simulated_margin,
    table_margin,
)
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import POINTS, DamperState, TrackSettings, simulate


def test_rule_is_the_half_rate_quantile_and_the_largest_value_of_a_small_set():
    rng = np.random.default_rng(0)
    s = rng.normal(size=1000)
    m = margin_rule(s, 0.01)
    # 1 - 0.005 of 1000 values: at most 5 above it, and it is one of them.
    assert np.sum(s > m) <= 5 and m in s
    assert margin_rule(s[:150], 0.01) == s[:150].max()


@pytest.mark.parametrize("bad", [[], [0.1, np.nan]])
def test_rule_refuses_no_or_non_finite_statistics(bad):
    with pytest.raises(ParameterError, match="finite decision statistic"):
        margin_rule(np.array(bad), 0.01)


def test_table_is_keyed_by_sorted_sets_of_known_points():
    assert POINT_SET_MARGINS, "the point-set table is empty"
    for key, value in POINT_SET_MARGINS.items():
        assert list(key) == sorted(key) and set(key) <= set(POINTS)
        assert np.isfinite(value)
    # Every pair a user may pass is in the table (issue 8, item 2), in any order.
    for pair in itertools.combinations(POINTS, 2):
        assert table_margin(pair[::-1]) == POINT_SET_MARGINS[point_set_key(pair)]


def test_detector_takes_the_table_for_its_points_and_the_count_rule_otherwise(monkeypatch):
    pair = ("B21", "B")
    det = KalmanDetector(points=pair).fit(None)
    assert det.margin_ == POINT_SET_MARGINS[point_set_key(pair)]
    corners = KalmanDetector().fit(None)
    assert corners.margin_ == POINT_SET_MARGINS[point_set_key(corners.points_)]
    assert KalmanDetector(points=pair, margin=0.1).fit(None).margin_ == 0.1
    # A set the table lacks falls back on the number of points.
    monkeypatch.delitem(POINT_SET_MARGINS, point_set_key(pair))
    assert KalmanDetector(points=pair).fit(None).margin_ == DEFAULT_MARGINS[2]


@pytest.fixture(scope="module")
def short_records():
    track = TrackSettings(length=400.0, synthesis="gaussian", cross_level_sigma=0.5e-3)
    healthy = simulate(100.0, track=track, fs=100.0, seed=3)
    failed = simulate(100.0, damper=DamperState({"21": 0.0}), track=track, fs=100.0, seed=4)
    return healthy, failed


def test_statistic_above_the_margin_is_exactly_a_detected_fault(short_records):
    det = KalmanDetector(points=("B21", "B22")).fit(None)
    stat = det.decision_statistic(list(short_records))
    found = [d.damper != "none" for d in det.detect(list(short_records))]
    assert found == list(stat > det.margin_)
    assert found == [False, True]


def test_a_simulated_margin_of_a_small_set_is_its_largest_healthy_statistic():
    det = KalmanDetector(points=("B11", "B22"))
    result = simulated_margin(det, n_records=4, seed=5)
    assert result.n_records == 4 and result.margin == result.statistic.max()
    assert det.margin is None  # the detector given is not changed
