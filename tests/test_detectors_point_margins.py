"""The Kalman bank's margin follows the points it is given."""

import dataclasses
import importlib
import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from damperwatch.detectors.kalman import DEFAULT_MARGINS, KalmanDetector
from damperwatch.detectors.point_margins import (
    GRID_POINT_SET_MARGINS,
    MIN_EXCEEDANCES,
    POINT_SET_MARGINS,
    TAIL_FRACTION,
    margin_rule,
    point_set_key,
    pool_margin,
    simulated_margin,
    table_margin,
    tail_margin,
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


def test_tail_fit_finds_the_quantile_of_an_exponential_tail():
    # Exp(1): the 1 - 0.005 point is log(200) exactly; 500 excesses fix the scale to ~5 %.
    s = np.random.default_rng(1).exponential(size=5000)
    assert tail_margin(s, 0.01) == pytest.approx(math.log(200.0), abs=0.35)


def test_tail_fit_errs_high_on_a_lighter_than_exponential_tail():
    # N(0, 1): above u = 1.2816 (the 90 % point) the mean excess is
    # phi(u) / 0.1 - u = 0.4735, so the fit's 99.5 % point is u + 0.4735 log(20) = 2.70,
    # above the true 2.576: conservative, by a known amount.
    s = np.random.default_rng(2).normal(size=20000)
    q = tail_margin(s, 0.01)
    assert q == pytest.approx(1.2816 + 0.4735 * math.log(20.0), abs=0.06)
    assert q > 2.576


def test_tail_fit_moves_with_the_statistic_and_needs_a_tail():
    s = np.random.default_rng(3).gamma(2.0, size=400)
    assert tail_margin(3.0 + 0.5 * s, 0.01) == pytest.approx(3.0 + 0.5 * tail_margin(s, 0.01))
    # A rate whose point lies inside the bulk: the empirical point.
    assert tail_margin(s, 0.4) == margin_rule(s, 0.4)
    with pytest.raises(ParameterError, match="at least 10 healthy statistics above"):
        tail_margin(s[:60], 0.01)
    with pytest.raises(ParameterError, match="tail_fraction"):
        tail_margin(s, 0.01, tail_fraction=1.0)


def test_pool_rule_is_the_larger_estimate_and_the_largest_value_of_a_small_pool():
    rng = np.random.default_rng(4)
    for s in (rng.normal(size=480), rng.exponential(size=160), rng.standard_t(3, size=640)):
        assert pool_margin(s, 0.01) == max(margin_rule(s, 0.01), tail_margin(s, 0.01))
    small = rng.normal(size=math.ceil(MIN_EXCEEDANCES / TAIL_FRACTION) - 1)
    assert pool_margin(small, 0.01) == small.max()
    # Ties at the threshold leave no tail: the empirical point, no error.
    flat = np.r_[np.zeros(200), 1.0]
    assert pool_margin(flat, 0.01) == margin_rule(flat, 0.01)


def _analysis_module(name):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.pop(0)


def test_every_tabled_margin_is_the_pool_rule_on_its_stored_pool():
    # One rule for every point set: the table replays pool_margin on the stored
    # calibration statistics of the round in use (analysis/output/point_margins_2pass).
    pm = _analysis_module("point_margins")
    assert len(POINT_SET_MARGINS) == 2 ** len(POINTS) - 1
    for key, value in POINT_SET_MARGINS.items():
        stat, seeds = pm.round_pool(",".join(key))
        assert stat.size >= 160 and 800 in seeds
        assert value == pytest.approx(pool_margin(stat, 0.01), abs=5e-5), key


#: Pools beyond the four calibration seeds: B11,B12 took in the healthy records it had
#: been held out on when they showed its tail: seeds 2600 and 2810 (widened) and seed
#: 2795's nine reference rows (analysis/output/b11b12/protocol.md, protocol2.md); four
#: more pairs took in those 540 reference-row records (analysis/output/
#: pairs_reference_rows/protocol3.md).
WIDER_POOLS = {("B11", "B12"): {2600: 200, 2795: 540, 2810: 300},
               **{pair: {2795: 540} for pair in (("B", "B12"), ("B", "B21"), ("B", "B22"),
                                                 ("B12", "B22"))}}


def _assert_pool(pm, key: tuple[str, ...], want: dict[int, int]) -> None:
    """The stored pool of ``key`` holds ``want`` records per seed, and the table's source
    line says so."""
    source = (Path(__file__).resolve().parents[1] / "damperwatch" / "detectors"
              / "point_margins.py").read_text()
    stat, seeds = pm.round_pool(",".join(key))
    assert stat.size == sum(want.values()), key
    assert {s: seeds.count(s) for s in set(seeds)} == want, key
    assert (f"{key!r}: {POINT_SET_MARGINS[key]:.4f},  # {stat.size} records, seeds "
            f"{', '.join(map(str, sorted(want)))}") in source, key


def test_every_pair_has_a_pool_of_640_from_four_calibration_seeds():
    # Issue 8, item 2: a pool of 160 is too small for a 1 % point (the margin is then its
    # largest value), so every pair's entry comes from 160 healthy records of each of the
    # calibration seeds 800, 801, 810, 811 (round pairs640), and says so in its comment.
    pm = _analysis_module("point_margins")
    for pair in itertools.combinations(sorted(POINTS), 2):
        _assert_pool(pm, pair, {800: 160, 801: 160, 810: 160, 811: 160,
                                **WIDER_POOLS.get(pair, {})})


#: Singles, triples and quads with B: seed 800's 160, and seed 2795's 540 reference-row
#: records where they raised more than 5 of them (analysis/output/sets_reference_rows/
#: protocol4.md: B,B11,B22 alone, 11/540).
OTHER_WIDER_POOLS = {("B", "B11", "B22"): {2795: 540}}


def test_singles_triples_and_quads_keep_seed_800s_pool_but_where_protocol4_widened_it():
    pm = _analysis_module("point_margins")
    for n in (1, 3, 4):
        for key in itertools.combinations(sorted(POINTS), n):
            if key != ("B11", "B12", "B21", "B22"):  # the four corners: their own round
                _assert_pool(pm, key, {800: 160, **OTHER_WIDER_POOLS.get(key, {})})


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
    corners = KalmanDetector(healthy_grid=False).fit(None)
    assert corners.margin_ == POINT_SET_MARGINS[point_set_key(corners.points_)]
    grid = KalmanDetector().fit(None)  # the four corners decide with the healthy grid
    assert grid.margin_ == GRID_POINT_SET_MARGINS[point_set_key(grid.points_)]
    assert KalmanDetector(points=pair, margin=0.1).fit(None).margin_ == 0.1
    # A set the table lacks falls back on the number of points.
    monkeypatch.delitem(POINT_SET_MARGINS, point_set_key(pair))
    assert KalmanDetector(points=pair).fit(None).margin_ == DEFAULT_MARGINS[2]


def _with_sensor_noise(rec, seed):
    """The record with the hard conditions' sensor noise (0.02 m/s^2 plus 2 % of each
    channel's RMS): the margins hold for the conditions they were set on, which always
    have it (a noise-free 400 m healthy record scores 0.019 on B21,B22 since round
    b2pair, above its margin of 0.008; docs/evaluation.md)."""
    acc = rec.accelerations
    std = np.sqrt(0.02**2 + (0.02 * np.sqrt(np.mean(acc**2, axis=1))) ** 2)
    noise = std[:, None] * np.random.default_rng(seed).standard_normal(acc.shape)
    return dataclasses.replace(rec, accelerations=acc + noise)


@pytest.fixture(scope="module")
def short_records():
    track = TrackSettings(length=400.0, synthesis="gaussian", cross_level_sigma=0.5e-3)
    healthy = simulate(100.0, track=track, fs=100.0, seed=3)
    failed = simulate(100.0, damper=DamperState({"21": 0.0}), track=track, fs=100.0, seed=4)
    return _with_sensor_noise(healthy, 3), _with_sensor_noise(failed, 4)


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
