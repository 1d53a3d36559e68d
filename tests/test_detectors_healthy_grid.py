"""The Kalman bank's healthy grid: the bank at 27 centres of the bogie's common terms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import damperwatch.detectors.healthy_grid as healthy_grid
import damperwatch.detectors.kalman as kalman
from damperwatch.detectors.healthy_grid import GRID_CENTRES, GRID_STEP, in_grid_gate
from damperwatch.detectors.kalman import _COMMON, COMMON_NUISANCE, KalmanDetector
from damperwatch.detectors.point_margins import GRID_POINT_SET_MARGINS, POINT_SET_MARGINS
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import BogieParameters, DamperState, TrackSettings, simulate

CORNERS4 = ("B11", "B12", "B21", "B22")


def _short(damper=None, params=None, seed=3, speed=120.0, length=400.0):
    track = TrackSettings(length=length, synthesis="gaussian", cross_level_sigma=0.5e-3)
    return simulate(speed, damper, params=params, track=track, fs=100.0, seed=seed)


def test_the_grid_is_every_combination_of_three_steps_in_c_b_k_b_and_m_b():
    assert COMMON_NUISANCE[:3] == ("c_b", "k_b", "m_b")
    got = {tuple(np.round(c[:3] / GRID_STEP).astype(int)) for c in GRID_CENTRES}
    assert got == set(itertools.product((-1, 0, 1), repeat=3))
    assert len(GRID_CENTRES) == 27 and all(c[3] == 0.0 for c in GRID_CENTRES)
    # Every centre lies inside the healthy family's box (mismatch 10 %).
    assert max(np.abs(c).max() for c in GRID_CENTRES) < KalmanDetector().mismatch


def test_gate_is_open_below_and_closed_above():
    low, high = healthy_grid.GRID_GATE
    assert not in_grid_gate(low) and in_grid_gate(low + 1e-9)
    assert in_grid_gate(high) and not in_grid_gate(high + 1e-9)


def test_records_outside_the_gate_score_exactly_as_without_the_grid():
    """A record far from the margin either way is left to the default bank, bit for bit."""
    recs = [_short(seed=11), _short(DamperState({"12": 0.0}), seed=12)]
    plain = KalmanDetector(healthy_grid=False).fit(None)
    stat = plain.decision_statistic(recs)
    assert not any(in_grid_gate(s) for s in stat), stat  # the premise of the test
    grid = KalmanDetector(healthy_grid=True).fit(None)
    np.testing.assert_array_equal(grid.decision_statistic(recs), stat)
    np.testing.assert_array_equal(grid.log_likelihood(recs), plain.log_likelihood(recs))


def test_grid_fits_every_hypothesis_at_least_as_well_as_the_model_centred_pass(monkeypatch):
    """The grid's best fit over 27 centres includes the model's own: no hypothesis can fit
    worse than in the bank's single pass about Table 1."""
    monkeypatch.setattr(healthy_grid, "GRID_GATE", (-np.inf, np.inf))
    rec = _short(seed=13)
    one_pass = KalmanDetector(relinearise=False, healthy_grid=False).fit(None)
    grid = KalmanDetector(healthy_grid=True).fit(None)
    ll_one, ll_grid = one_pass.log_likelihood([rec]), grid.log_likelihood([rec])
    assert np.all(ll_grid >= ll_one)
    assert np.any(ll_grid > ll_one + 1.0)  # and other centres do win somewhere


def test_grid_finds_a_bogie_sitting_at_one_of_its_centres(monkeypatch):
    """A healthy bogie with c_b, k_b and m_b each 7.5 % off Table 1 (the direction the
    single linearisation misreads: m_b up, k_b down): the grid's healthy fit puts its
    common terms within 2.5 % of the truth, and it is no less healthy than by default."""
    monkeypatch.setattr(healthy_grid, "GRID_GATE", (-np.inf, np.inf))
    p = BogieParameters()
    true = np.array([-GRID_STEP, -GRID_STEP, GRID_STEP])
    bogie = p.with_changes(c_b=p.c_b * (1 + true[0]), k_b=p.k_b * (1 + true[1]),
                           m_b=p.m_b * (1 + true[2]))
    rec = _short(params=bogie, seed=14, length=1000.0)
    plain = KalmanDetector(healthy_grid=False).fit(None)
    grid = KalmanDetector(healthy_grid=True).fit(None)
    theta = grid._scan([rec]).theta[0, 0, _COMMON[:3]]
    np.testing.assert_allclose(theta, true, atol=0.025)
    assert grid.decision_statistic([rec])[0] <= plain.decision_statistic([rec])[0] + 1e-12


def test_margin_follows_the_grid_table_and_refuses_the_speed_margins():
    assert KalmanDetector(healthy_grid=True).fit(None).margin_ == \
        GRID_POINT_SET_MARGINS[tuple(sorted(CORNERS4))]
    assert KalmanDetector(healthy_grid=False).fit(None).margin_ == \
        POINT_SET_MARGINS[tuple(sorted(CORNERS4))]
    # A set with no grid margin keeps its flat one; a given margin wins.
    three = ("B", "B11", "B22")
    assert three not in GRID_POINT_SET_MARGINS
    assert KalmanDetector(points=three, healthy_grid=True).fit(None).margin_ == \
        POINT_SET_MARGINS[three]
    assert KalmanDetector(healthy_grid=True, margin=0.03).fit(None).margin_ == 0.03
    with pytest.raises(ParameterError, match="healthy_grid=False"):
        KalmanDetector(healthy_grid=True, speed_margin=True).fit(None)
    with pytest.raises(ParameterError, match="healthy_grid must be True, False or None"):
        KalmanDetector(healthy_grid="yes").fit(None)


def test_refining_passes_are_j_btheta_steps_of_one_grid_step():
    assert [tuple(s) for s in healthy_grid.GRID_REFINE] == [
        (0.0, 0.0, 0.0, -GRID_STEP), (0.0, 0.0, 0.0, GRID_STEP)]


def test_refining_passes_fit_every_hypothesis_at_least_as_well_as_the_27_centres(
        monkeypatch):
    """The 29 passes include the 27: no hypothesis fits worse with the refinement, and on
    a bogie with J_btheta 10 % below Table 1 (which no centre has) some fit better."""
    monkeypatch.setattr(healthy_grid, "GRID_GATE", (-np.inf, np.inf))
    p = BogieParameters()
    rec = _short(params=p.with_changes(J_btheta=p.J_btheta * 0.9), seed=20, length=1000.0)
    ll_refined = KalmanDetector(healthy_grid=True).fit(None).log_likelihood([rec])
    monkeypatch.setattr(kalman, "GRID_REFINE", ())
    ll_27 = KalmanDetector(healthy_grid=True).fit(None).log_likelihood([rec])
    assert np.all(ll_refined >= ll_27)
    assert np.any(ll_refined > ll_27 + 1.0)


def test_refining_passes_sit_at_the_healthy_bogies_best_centre(monkeypatch):
    """The two last passes are the centre where the healthy bogie fits best among the 27,
    with J_btheta one grid step down and up."""
    monkeypatch.setattr(healthy_grid, "GRID_GATE", (-np.inf, np.inf))
    calls = []
    original = KalmanDetector._bank_profile

    def spy(self, y, start, speed_kmh, fs, track, centre):
        out = original(self, y, start, speed_kmh, fs, track, centre)
        calls.append((np.zeros(4) if centre is None else np.asarray(centre), out[0].ll[0]))
        return out

    monkeypatch.setattr(KalmanDetector, "_bank_profile", spy)
    p = BogieParameters()
    rec = _short(params=p.with_changes(J_btheta=p.J_btheta * 1.09, c_b=p.c_b * 0.93),
                 seed=17, length=1000.0)
    KalmanDetector(healthy_grid=True).fit(None).decision_statistic([rec])
    grid, refine = calls[-29:-2], calls[-2:]
    assert [tuple(c) for c, _ in grid] == [tuple(c) for c in GRID_CENTRES]
    best = grid[int(np.argmax([ll for _, ll in grid]))][0]
    assert len(refine) == 2
    for (c, _), step in zip(refine, (-GRID_STEP, GRID_STEP)):
        np.testing.assert_array_equal(c, best + np.array([0.0, 0.0, 0.0, step]))
