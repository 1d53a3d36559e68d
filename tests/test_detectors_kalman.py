"""Kalman-filter residual bank: track shaping filter, delay, filterpy agreement, detection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.base import clone

from damperwatch.detectors.base import LABELS
from damperwatch.detectors.filterpy_adapter import run_filterpy
from damperwatch.detectors.kalman import KalmanDetector, filter_model, steady_state_filter
from damperwatch.detectors.shaping import (
    cross_level_constant,
    cross_level_filter,
    pade_delay,
    track_input_model,
    vertical_filter,
)
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.simulators import BogieParameters, DamperState, TrackSettings, simulate
from damperwatch.simulators.track import cross_level_psd, quality_constant, vertical_psd

SPEED = 120.0
FS = 200.0


def _record(damper: DamperState | None = None, seed: int = 3, sigma: float = 1.4e-3):
    track = TrackSettings(length=700.0, sigma=sigma, synthesis="gaussian")
    return simulate(SPEED, damper, track=track, seed=seed, fs=FS)


@pytest.fixture(scope="module")
def detector():
    return KalmanDetector().fit()


# shaping filter and delay --------------------------------------------------------------

def test_shaping_filters_reproduce_the_ore_b176_spectra():
    w = np.geomspace(0.01, 3.0, 25)
    level = vertical_filter(1.4e-3)
    np.testing.assert_allclose(level.psd(w), vertical_psd(w, quality_constant(1.4e-3)),
                               rtol=1e-10)
    cross = cross_level_filter(0.8e-3)
    np.testing.assert_allclose(cross.psd(w), cross_level_psd(w, cross_level_constant(0.8e-3)),
                               rtol=1e-10)


def test_shaping_filter_sigma_over_the_uic_band():
    """(1 / 2 pi) int Phi over 3-25 m of the filter's PSD is sigma^2 (paper eq. 40)."""
    import scipy.integrate

    f = vertical_filter(1.7e-3)
    lo, hi = 2 * math.pi / 25, 2 * math.pi / 3
    var = scipy.integrate.quad(lambda x: f.psd([x])[0], lo, hi, limit=200)[0] / (2 * math.pi)
    assert math.sqrt(var) == pytest.approx(1.7e-3, rel=1e-6)
    # Total variance from the Lyapunov equation equals the closed-form integral
    # (1/2pi) int_0^inf A Oc^2 / ((W^2+Or^2)(W^2+Oc^2)) dW = A Oc / (4 Or (Or + Oc)).
    from damperwatch.simulators.track import OMEGA_C, OMEGA_R

    A = quality_constant(1.7e-3)
    assert f.variance == pytest.approx(A * OMEGA_C / (4 * OMEGA_R * (OMEGA_R + OMEGA_C)),
                                       rel=1e-8)


@pytest.mark.parametrize("order, tol", [(5, 5e-3), (6, 3e-4)])
def test_pade_delay_matches_the_exponential_up_to_the_shortest_wavelength(order, tol):
    A, B, C, D = pade_delay(order)
    p = np.linspace(0.0, 2 * math.pi * 2.5 / 3.0, 200)  # W 2 a_b up to the 3 m wavelength
    G = np.array([(C @ np.linalg.solve(1j * x * np.eye(order) - A, B) + D)[0, 0] for x in p])
    assert np.max(np.abs(G - np.exp(-1j * p))) < tol
    np.testing.assert_allclose(np.abs(G), 1.0, rtol=1e-10)  # all-pass


def test_trailing_wheels_see_the_leading_wheels_delayed():
    speed, wheelbase = 30.0, 2.5
    m = track_input_model(speed, 1.4e-3, 0.7e-3, wheelbase)
    n = m.A.shape[0]
    for omega in (2.0, 20.0, 50.0):
        T = m.E @ np.linalg.solve(1j * omega * np.eye(n) - m.A, m.G)  # (4 wheels, 2 noises)
        delay = np.exp(-1j * omega * wheelbase / speed)
        np.testing.assert_allclose(T[2:], T[:2] * delay, atol=3e-4 * np.abs(T).max())
        # Rails differ by the cross-level only: wheel 12 - wheel 11 = c.
        np.testing.assert_allclose(T[1, 0], T[0, 0])


# steady-state path against filterpy ----------------------------------------------------

def _one_model(damper=None):
    return filter_model(BogieParameters(), damper or DamperState(), SPEED, 100.0,
                        ("B11", "B12", "B21", "B22"), 1.4e-3, 0.7e-3, 0.02, 6)


def test_steady_state_innovations_match_filterpy_after_convergence():
    rec = _record(DamperState({"21": 0.3}))
    y = rec.accelerations[1:, ::2]  # B11..B22 at 100 Hz
    model = _one_model()
    fast = steady_state_filter(model)
    nu = fast.innovations(y)
    ref = run_filterpy(model.F, model.H, model.Q, model.R, y.T)  # P0 = Q, far from steady
    # filterpy's covariance converges to the Riccati solution ...
    np.testing.assert_allclose(ref.P_prior, fast.P, rtol=1e-5, atol=1e-8 * np.abs(fast.P).max())
    # ... and its state estimate follows, at the rate of the slowest closed-loop
    # mode (|mu| = 0.996 per step here: the long-wavelength track states).
    scale = np.abs(y).max()
    err = np.abs(nu.T - ref.innovations).max(axis=1) / scale
    assert err[300] > 1e-4  # the start differs: the comparison is not trivially true
    assert err[1500:].max() < 1e-4 and err[-100:].max() < 1e-5
    Sinv = np.linalg.inv(fast.S)
    m = y.shape[0]
    ll_fast = -0.5 * (np.einsum("in,ij,jn->n", nu, Sinv, nu) + fast.logdet_S
                      + m * math.log(2 * math.pi))
    np.testing.assert_allclose(ll_fast[1500:], ref.log_likelihood[1500:], rtol=1e-3, atol=5e-3)
    assert ll_fast[1500:].sum() == pytest.approx(ref.log_likelihood[1500:].sum(), rel=1e-4)


def test_filterpy_started_at_the_riccati_solution_agrees_from_the_first_sample():
    y = _record().accelerations[1:, ::2][:, :400]
    model = _one_model(DamperState({"12": 0.0}))
    fast = steady_state_filter(model)
    post = fast.P - fast.K @ fast.S @ fast.K.T  # posterior covariance: predict() gives P
    ref = run_filterpy(model.F, model.H, model.Q, model.R, y.T, P0=post)
    np.testing.assert_allclose(fast.innovations(y).T, ref.innovations, rtol=1e-7,
                               atol=1e-9 * np.abs(y).max())


def test_both_methods_of_the_detector_give_the_same_likelihoods():
    rec = _record(DamperState({"11": 0.0}))
    kw = dict(levels=(0.0,), tolerance=0.0)
    fast = KalmanDetector(**kw).fit().log_likelihood([rec])[0]
    slow = KalmanDetector(method="filterpy", **kw).fit().log_likelihood([rec])[0]
    # filterpy starts from P0 = Q and is still converging early after the lead-in.
    np.testing.assert_allclose(fast, slow, rtol=2e-3)
    assert np.argmax(fast) == np.argmax(slow)
    np.testing.assert_allclose(fast - fast.max(), slow - slow.max(), atol=2e-3 * np.ptp(fast))


# detection ------------------------------------------------------------------------------

def test_healthy_record_is_none(detector):
    rec = _record(seed=11)
    assert detector.predict([rec])[0] == "none"
    det = detector.detect([rec])[0]
    assert det.remaining_fraction == 1.0 and det.fault_score < 0.5
    assert sum(det.scores.values()) == pytest.approx(1.0)


@pytest.mark.parametrize("corner", ["11", "12", "21", "22"])
def test_fully_failed_damper_is_found_with_its_severity(detector, corner):
    rec = _record(DamperState({corner: 0.0}), seed=20 + int(corner))
    scores = detector.class_scores([rec])
    assert scores.shape == (1, len(LABELS))
    np.testing.assert_allclose(scores.sum(axis=1), 1.0)
    label = detector.predict([rec])
    assert label[0] == corner
    assert detector.remaining_fraction([rec], label)[0] < 0.1


def test_intermediate_severity_is_interpolated(detector):
    rec = _record(DamperState({"22": 0.5}), seed=5)
    label = detector.predict([rec])
    assert label[0] == "22"
    assert abs(detector.remaining_fraction([rec], label)[0] - 0.5) < 0.1


def test_likelihood_differences_do_not_depend_on_the_track_sigma(detector):
    """The profiled scale makes the bank blind to sigma: records at 1 and 2 mm of
    one seed are exact multiples, and so LL differences must be equal."""
    a, b = (_record(DamperState({"12": 0.4}), seed=8, sigma=s) for s in (1.0e-3, 2.0e-3))
    np.testing.assert_allclose(b.accelerations, 2 * a.accelerations, rtol=1e-9, atol=1e-12)
    la, lb = detector.log_likelihood([a, b])
    np.testing.assert_allclose(la - la.max(), lb - lb.max(), atol=1e-5 * np.abs(la).max())


# input checks and scikit-learn conventions ----------------------------------------------

def test_missing_point_is_named(detector):
    rec = _record().select(["B", "B11", "B12", "B21"])
    with pytest.raises(InputDataError, match="B22"):
        detector.predict([rec])


def test_two_point_bank_runs_on_a_two_channel_record():
    rec = _record(DamperState({"11": 0.0}), seed=21).select(["B11", "B12"])
    det = KalmanDetector(points=("B11", "B12")).fit()
    assert det.predict([rec])[0] == "11"


def test_init_stores_only_and_fit_validates():
    det = KalmanDetector(points=("B13",), measurement_noise=-1.0, levels=(1.2,))
    assert det.points == ("B13",) and det.measurement_noise == -1.0
    with pytest.raises(ParameterError):
        det.fit()
    with pytest.raises(ParameterError, match="method"):
        KalmanDetector(method="ukf").fit()
    with pytest.raises(ParameterError, match="1 - tolerance"):
        KalmanDetector(levels=(0.0, 0.97)).fit()


def test_clone_and_params_round_trip():
    det = KalmanDetector(points=("B11", "B22"), levels=(0.0, 0.5), threshold=0.7)
    params = det.get_params()
    assert params["points"] == ("B11", "B22") and params["threshold"] == 0.7
    twin = clone(det)
    assert twin.get_params() == params and twin is not det
    twin.set_params(threshold=0.6, sigma=2e-3)
    assert twin.threshold == 0.6 and twin.sigma == 2e-3 and det.threshold == 0.7
    assert not hasattr(twin, "points_")
    fitted = twin.fit()
    assert fitted is twin and fitted.points_ == ("B11", "B22")
    assert len(fitted.hypothesis_labels_) == 1 + 8 + 4 * 2
