"""Kalman-filter residual bank: track shaping filter, delay, filterpy agreement, detection."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.signal
from sklearn.base import clone

from damperwatch.detectors import kalman
from damperwatch.detectors.base import LABELS
from damperwatch.detectors.boxqp import box_qp
from damperwatch.detectors.filterpy_adapter import run_filterpy
from damperwatch.detectors.hypotheses import Hypothesis
from damperwatch.detectors.kalman import (
    COMMON_NUISANCE,
    REDUCED_NUISANCE,
    KalmanDetector,
    filter_model,
    modal_innovations,
    nuisance_design,
    solve_riccati,
    steady_state_filter,
)
from damperwatch.detectors.shaping import (
    cross_level_constant,
    cross_level_filter,
    pade_delay,
    track_input_model,
    vertical_filter,
)
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators import BogieParameters, DamperState, TrackSettings, simulate
from damperwatch.simulators.track import cross_level_psd, quality_constant, vertical_psd

SPEED = 120.0
FS = 200.0


def _record(damper: DamperState | None = None, seed: int = 3, sigma: float = 1.4e-3,
            params: BogieParameters | None = None, speed: float = SPEED, length: float = 700.0):
    track = TrackSettings(length=length, sigma=sigma, synthesis="gaussian")
    return simulate(speed, damper, params, track=track, seed=seed, fs=FS)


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


def test_lowpassed_spectra_are_the_ore_b176_times_a_butterworth():
    """Above the shortest wavelength the model must expect (almost) no track."""
    w = np.geomspace(0.05, 10.0, 30)
    wc = 2 * math.pi / 3.0
    for order in (2, 4):
        butterworth = 1.0 / (1.0 + (w / wc) ** (2 * order))  # |B(iW)|^2, independent formula
        level = vertical_filter(1.4e-3, wavelength_min=3.0, lowpass_order=order)
        np.testing.assert_allclose(level.psd(w), vertical_psd(w, quality_constant(1.4e-3))
                                   * butterworth, rtol=1e-8)
        cross = cross_level_filter(0.8e-3, wavelength_min=3.0, lowpass_order=order)
        np.testing.assert_allclose(
            cross.psd(w), cross_level_psd(w, cross_level_constant(0.8e-3)) * butterworth,
            rtol=1e-8)
    with pytest.raises(ParameterError, match="wavelength_min"):
        vertical_filter(1.4e-3, wavelength_min=-1.0)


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


@pytest.mark.parametrize("speed, damper", [(60.0, DamperState()),
                                           (140.0, DamperState({"12": 0.0}))])
def test_doubling_riccati_solution_matches_scipy(speed, damper):
    model = filter_model(BogieParameters(), damper, speed, 100.0, ("B11", "B12", "B21", "B22"),
                         1.4e-3, 0.7e-3, 0.02, 6, 3.0, 4)
    P = solve_riccati(model.F, model.H, model.Q, model.R)
    import scipy.linalg

    ref = scipy.linalg.solve_discrete_are(model.F.T, model.H.T, model.Q, model.R)
    np.testing.assert_allclose(P, ref, atol=2e-5 * np.abs(ref).max())
    F, H, Q, R = model.F, model.H, model.Q, model.R
    residual = F @ P @ F.T - F @ P @ H.T @ np.linalg.solve(H @ P @ H.T + R, H @ P @ F.T) + Q - P
    assert np.abs(residual).max() < 3e-6 * np.abs(P).max()  # scipy's own: 1e-8 to 1e-6


def test_doubling_riccati_solves_the_case_the_schur_method_fails_on():
    """scipy's ordqz fails on this pencil; the doubling solution satisfies the DARE."""
    F, H, Q, R = (getattr(filter_model(BogieParameters(), DamperState({"21": 0.7}), 112.0,
                                       100.0, ("B11", "B12", "B21", "B22"), 1.4e-3, 0.7e-3,
                                       0.02, 6, 3.0, 4), k) for k in "FHQR")
    P = solve_riccati(F, H, Q, R)
    S = H @ P @ H.T + R
    residual = F @ P @ F.T - F @ P @ H.T @ np.linalg.solve(S, H @ P @ F.T) + Q - P
    assert np.abs(residual).max() < 1e-6 * np.abs(P).max()
    closed = F @ (np.eye(F.shape[0]) - P @ H.T @ np.linalg.solve(S, H))
    assert np.abs(np.linalg.eigvals(closed)).max() < 1.0  # the stabilising solution


def test_filterpy_started_at_the_riccati_solution_agrees_from_the_first_sample():
    y = _record().accelerations[1:, ::2][:, :400]
    model = _one_model(DamperState({"12": 0.0}))
    fast = steady_state_filter(model)
    post = fast.P - fast.K @ fast.S @ fast.K.T  # posterior covariance: predict() gives P
    ref = run_filterpy(model.F, model.H, model.Q, model.R, y.T, P0=post)
    np.testing.assert_allclose(fast.innovations(y).T, ref.innovations, rtol=1e-7,
                               atol=1e-9 * np.abs(y).max())


@pytest.mark.parametrize("kw", [dict(tolerance=0.0, mismatch=0.0), dict()],
                         ids=["plain bank", "profiled"])
def test_both_methods_of_the_detector_give_the_same_likelihoods(kw):
    """filterpy's loop (started at the steady-state covariance) and the modal path run
    the same filter: same innovations, so the same profiled likelihoods."""
    rec = _record(DamperState({"11": 0.0}), length=500.0)
    fast = KalmanDetector(levels=(0.0,), **kw).fit().log_likelihood([rec])[0]
    slow = KalmanDetector(levels=(0.0,), method="filterpy", **kw).fit().log_likelihood([rec])[0]
    # ~1e-6 apart: filterpy's covariance update accumulates rounding over the steps
    # (the profile's sensitivities, differences over 3 % steps, amplify it a little).
    np.testing.assert_allclose(fast, slow, rtol=1e-5)
    assert np.argmax(fast) == np.argmax(slow) == 1


# the fast path against the straightforward computation ----------------------------------

def _lfilter_innovations(filt, y):
    """The modal recursion run sequentially, one scipy.signal.lfilter per mode."""
    g = filt.forcing @ y
    z = np.empty_like(g)
    for i, mu in enumerate(filt.mu):
        z[i] = scipy.signal.lfilter([0.0, 1.0], [1.0, -mu], g[i])
    return y - (filt.output.real @ z.real - filt.output.imag @ z.imag)


def _reference_riccati(F, H, Q, R, tol=1e-13):
    """The doubling as first written (two LU solves a step, then one Newton step)."""
    import scipy.linalg

    A, G, X, eye = F.T.copy(), H.T @ np.linalg.solve(R, H), Q.copy(), np.eye(F.shape[0])
    while True:
        W = eye + G @ X
        WA, WG = np.linalg.solve(W, A), np.linalg.solve(W, G)
        X_new = X + A.T @ X @ WA
        G, A = G + A @ WG @ A.T, A @ WA
        done = np.abs(X_new - X).max() <= tol * np.abs(X_new).max()
        X = X_new
        if done:
            L = F @ X @ H.T @ np.linalg.inv(H @ X @ H.T + R)
            X = scipy.linalg.solve_discrete_lyapunov(F - L @ H, L @ R @ L.T + Q)
            return 0.5 * (X + X.T)


def _predictor_loop(filt, y):
    """Innovations of the constant-gain predictor, state by state (no modal form)."""
    F, H, K = filt.model.F, filt.model.H, filt.K
    x = np.zeros(F.shape[0])
    nu = np.empty_like(y)
    for k in range(y.shape[1]):
        nu[:, k] = y[:, k] - H @ x
        x = F @ (x + K @ nu[:, k])
    return nu


def _filters():
    return [steady_state_filter(filter_model(BogieParameters(), d, v, 100.0,
                                             ("B11", "B12", "B21", "B22"), 1.4e-3, xl, 0.02, 6,
                                             3.0, 4))
            for d, v, xl in ((DamperState(), 140.0, 0.7e-3),
                             (DamperState({"21": 0.0}), 60.0, 0.07e-3),
                             (DamperState({"12": 0.4}), 100.0, 0.2e-3))]


@pytest.mark.parametrize("n", [1, 37, 64, 65, 1000])
def test_blocked_modal_pass_equals_the_sequential_recursion(n):
    """All modes of several filters in one blocked pass: the same sums as the sequential
    recursion in another order, so equal to it within rounding (observed 1e-15 of
    |y| at 2100 samples), for lengths shorter than, equal to and not a multiple of the
    block."""
    filters = _filters()
    y = _record().accelerations[1:, ::2][:, :n]
    fast = modal_innovations(filters, y)
    scale = np.abs(y).max()
    for filt, nu in zip(filters, fast):
        np.testing.assert_allclose(nu, _lfilter_innovations(filt, y), rtol=0, atol=1e-13 * scale)
    # And against the predictor run state by state, with no eigen-decomposition: the
    # modal form's own rounding is what is left (eigenvector condition numbers about
    # 1e6 here; observed a few 1e-12 of |y|).
    for filt, nu in zip(filters, fast[:2]):
        np.testing.assert_allclose(nu[:, :300], _predictor_loop(filt, y[:, :300]), rtol=0,
                                   atol=1e-9 * scale)


def test_filter_model_arithmetic_is_the_plain_construction():
    """filter_model's cached split (everything but the sensor noise) computes F, H, Q
    exactly as the plain construction does: the model in its states scaled by the
    stationary standard deviations, discretised by Van Loan's exponential."""
    import scipy.linalg

    from damperwatch.detectors.discretise import discretise
    from damperwatch.simulators import POINTS, state_space
    from damperwatch.simulators.simulate import kmh_to_ms

    p, d, v, pts = BogieParameters(), DamperState({"21": 0.4}), 140.0, ("B11", "B12", "B21")
    ss = state_space(p, d)
    track = track_input_model(kmh_to_ms(v), 1.4e-3, 0.28e-3, 2 * p.a_b * 0.975, 6, 3.0, 4)
    nb, nt = ss.A.shape[0], track.A.shape[0]
    A = np.block([[ss.A, ss.B @ track.E], [np.zeros((nt, nb)), track.A]])
    G = np.vstack([np.zeros((nb, 2)), track.G])
    rows = [POINTS.index(q) for q in pts]
    H = np.hstack([ss.C[rows], ss.D[rows] @ track.E])
    W = G @ track.Qc @ G.T
    P = scipy.linalg.solve_continuous_lyapunov(A, -W)
    P = 0.5 * (P + P.T)
    scale = np.sqrt(np.clip(np.diag(P), 0.0, None))
    scale[scale < 1e-12 * scale.max()] = 1.0
    Ti = 1.0 / scale
    F, Q = discretise(Ti[:, None] * A * scale[None, :], Ti[:, None] * W * Ti[None, :], 0.01)
    for noise in (0.02, 0.056):  # the second shares the first's cached F, H, Q
        model = filter_model(p, d, v, 100.0, pts, 1.4e-3, 0.28e-3, noise, 6, 3.0, 4, 0.975)
        np.testing.assert_array_equal(model.F, F)
        np.testing.assert_array_equal(model.Q, Q)
        np.testing.assert_array_equal(model.H, H * scale[None, :])
        np.testing.assert_array_equal(model.R, noise**2 * np.eye(3))


def test_bank_likelihoods_equal_the_one_model_at_a_time_path(monkeypatch):
    """The default path (cached compact filters, every model of a step in one blocked
    pass, the inverse-based doubling) against the plain one: each model built and
    solved afresh by the doubling as first written, its innovations by one lfilter
    per mode.  Same track chosen, same profiled log-likelihood of every hypothesis
    within 2e-6 per sample (at most 1e-6 per sample, 1.2e-7 of the largest, on 40
    widened hard-condition records in analysis/kalman_fast_path_check.py, labels all
    identical): a Riccati solution is only defined to about 1e-7 of |P| by its
    conditioning, and the 3 % finite-difference sensitivities and the nuisance
    profile amplify that.  The decision margin is 0.0034 per sample."""
    rec = _record(DamperState({"12": 0.4}), seed=5, length=500.0)
    det = KalmanDetector().fit()
    fast = det._scored([rec]).details
    monkeypatch.setattr(kalman, "solve_riccati", _reference_riccati)

    def one_at_a_time(self, keys, y, start):
        out = []
        for key in keys:
            filt = steady_state_filter.__wrapped__(filter_model.__wrapped__(*key))
            nu = _lfilter_innovations(filt, y)[:, start:]
            out.append(kalman._Innovations(nu, filt.S, filt.logdet_S * nu.shape[1]))
        return out

    monkeypatch.setattr(KalmanDetector, "_innovations_batch", one_at_a_time)
    ref = det._scored([rec]).details
    np.testing.assert_array_equal(fast.track, ref.track)
    faults = det.hypothesis_corners_ != ""
    for name, keep in (("ll", slice(None)), ("ll_grid", faults), ("ll_held", slice(None))):
        np.testing.assert_allclose(getattr(fast, name)[0][keep], getattr(ref, name)[0][keep],
                                   rtol=0, atol=2e-6 * ref.n[0], err_msg=name)
    assert np.abs(fast.ll - ref.ll).max() > 0  # the two paths did not share one computation


# nuisance profile ----------------------------------------------------------------------

def test_box_qp_matches_scipy_bounded_least_squares():
    import scipy.optimize

    rng = np.random.default_rng(0)
    for _ in range(30):
        M = rng.standard_normal((20, 9))
        M[:, 0] = M[:, 1:5].sum(axis=1)  # redundant, like the common + per-corner changes
        A, u = M.T @ M, 5 * rng.standard_normal(9)
        lo = -rng.uniform(0.01, 0.1, 9)
        x = box_qp(A, u, lo, -lo)
        w, V = np.linalg.eigh(A)
        w = np.maximum(w, 1e-12 * w.max())
        ref = scipy.optimize.lsq_linear(np.sqrt(w)[:, None] * V.T, -(V.T @ u) / np.sqrt(w),
                                        bounds=(lo, -lo), method="bvls").x
        f = 0.5 * x @ A @ x + u @ x
        f_ref = 0.5 * ref @ A @ ref + u @ ref
        assert np.all(x >= lo - 1e-15) and np.all(x <= -lo + 1e-15)
        assert f <= f_ref + 1e-9 * abs(f_ref)


def test_nuisance_bounds_keep_a_healthy_bogie_healthy():
    """Healthy: each corner 1 + g + e, |g| <= mismatch, |e| <= tolerance; a failed
    damper moves only within its interval, without the common change."""
    t, m = 0.05, 0.03
    healthy = nuisance_design(Hypothesis("none", "", 1.0), (1.0, 1.0), t, m)
    corners = healthy.T[:4]  # damping of each corner from the free reduced parameters
    lo, hi = healthy.lower, healthy.upper
    # Extremes of a corner's damping and of the asymmetry between two corners.
    for x, bound in ((np.where(corners[0] > 0, lo, 0.0), -(t + m)),
                     (np.where(corners[0] > 0, hi, 0.0), t + m)):
        assert corners[0] @ x == pytest.approx(bound)
    x = np.where(corners[0] - corners[1] > 0, hi, np.where(corners[0] - corners[1] < 0, lo, 0))
    assert (corners[0] - corners[1]) @ x == pytest.approx(2 * t)  # not 2 (t + m)
    fault = nuisance_design(Hypothesis("21", "21", 0.6), (0.5, 0.7), t, m)
    row = fault.T[2]  # damping of corner 21: (0.6 + delta) (1 + g_d), linearised
    assert fault.free[0] and fault.free[-1]  # g_d is the first free column, delta the last
    common, delta = 0, fault.T.shape[1] - 1
    assert row[common] == pytest.approx(0.6) and row[delta] == 1.0
    assert np.count_nonzero(row) == 2  # no own tolerance change
    assert (fault.lower[delta], fault.upper[delta]) == pytest.approx((-0.1, 0.1))
    assert np.count_nonzero(fault.T[0]) == 2  # corner 11: common + own change
    held = nuisance_design(Hypothesis("none", "", 1.0), (1.0, 1.0), t, m, hold="12")
    assert np.count_nonzero(held.T[1]) == 1  # corner 12 only follows the common change


def test_profile_absorbs_a_mismatched_healthy_bogie():
    """A healthy bogie 4 % heavier and 4 % softer than the model: the plain bank finds
    a failed damper fits it better; the profiled bank calls it healthy, sees the frame
    heavier, and finds the bounce stiffness-to-mass ratio k_b / m_b (what the frame's
    accelerations fix: its bounce frequency squared) 0.96 / 1.04 of the model's."""
    bogie = BogieParameters().with_changes(m_b=2700.0 * 1.04, k_b=0.616e6 * 0.96)
    rec = _record(params=bogie, seed=4, speed=80.0, length=1000.0)
    # The plain bank: neither the bogie nor the track and sensor profiled.
    plain = KalmanDetector(tolerance=0.0, mismatch=0.0, delay_range=0.0,
                           profile_track=False).fit()
    profiled = KalmanDetector(delay_range=0.0, profile_track=False).fit()

    def gap(det):
        ll = det.log_likelihood([rec])[0]
        labels = det.hypothesis_labels_
        return ll[labels != "none"].max() - ll[labels == "none"].max()

    assert gap(plain) > 0 and plain.predict([rec])[0] != "none"
    assert gap(profiled) < 0 and profiled.predict([rec])[0] == "none"
    theta = profiled.nuisance_estimates([rec])[0, 0]
    est = dict(zip(REDUCED_NUISANCE, theta))
    assert est["m_b"] > 0.02
    assert (1 + est["k_b"]) / (1 + est["m_b"]) == pytest.approx(0.96 / 1.04, abs=0.03)


def test_a_centred_design_keeps_the_whole_bogie_within_the_mismatch():
    """Built at a bogie ``centre`` off the model's, the common terms are bounded so that
    the bogie's total change (1 + centre) (1 + g) - 1 spans exactly -m..m; the
    per-corner terms and the failed damper's offset are untouched."""
    t, m = 0.05, 0.10
    centre = np.array([0.075, -0.1, 0.025, -0.05])
    hyp = Hypothesis("21", "21", 0.6)
    plain = nuisance_design(hyp, (0.5, 0.7), t, m)
    moved = nuisance_design(hyp, (0.5, 0.7), t, m, centre=centre)
    full_lo, full_hi = np.zeros(len(REDUCED_NUISANCE)), np.zeros(len(REDUCED_NUISANCE))
    full_lo[moved.free], full_hi[moved.free] = moved.lower, moved.upper
    common = [REDUCED_NUISANCE.index(name) for name in COMMON_NUISANCE]
    np.testing.assert_allclose((1 + centre) * (1 + full_lo[common]) - 1, -m, atol=1e-15)
    np.testing.assert_allclose((1 + centre) * (1 + full_hi[common]) - 1, m, atol=1e-15)
    other = np.setdiff1d(np.flatnonzero(moved.free), common)
    plain_lo = np.zeros(len(REDUCED_NUISANCE))
    plain_lo[plain.free] = plain.lower
    np.testing.assert_array_equal(full_lo[other], plain_lo[other])
    np.testing.assert_array_equal(moved.T, plain.T)


def test_second_pass_fits_a_bogie_far_off_in_two_terms():
    """A healthy bogie 9 % heavier with 9 % softer springs (like the calibration record
    that scored 0.118 with one pass): the innovations are no longer linear in the
    nuisance that far from the bank's bogie, so the bank rebuilt where the first pass
    found the bogie fits it as healthy far better, its lead of a failed damper falls,
    and the estimates stay within the mismatch box of the model's bogie."""
    bogie = BogieParameters().with_changes(m_b=2700.0 * 1.09, k_b=0.616e6 * 0.91)
    rec = _record(params=bogie, seed=4, speed=80.0, length=1000.0)
    one = KalmanDetector(relinearise=False).fit()
    two = KalmanDetector().fit()

    def healthy_ll(det):
        return det.log_likelihood([rec])[0][det.hypothesis_labels_ == "none"].max()

    n = one._scan([rec]).n[0]
    assert healthy_ll(two) > healthy_ll(one) + 0.1 * n  # per sample, as m = 4 channels
    assert two.decision_statistic([rec])[0] < one.decision_statistic([rec])[0]
    theta = two.nuisance_estimates([rec])[0]
    common = [REDUCED_NUISANCE.index(name) for name in COMMON_NUISANCE]
    assert np.all(np.abs(theta[:, common]) <= two.mismatch + 1e-12)
    assert theta[0, REDUCED_NUISANCE.index("m_b")] > 0.05  # the heavier frame seen


def test_profiled_second_pass_delay_keeps_the_better_healthy_fit():
    """second_pass_delay="profiled" lets the first pass's delay compete with the new
    search at the re-centred bogie by the profiled healthy fit, so the healthy bogie
    fits at least as well as with the search alone; an unknown choice is refused."""
    bogie = BogieParameters().with_changes(m_b=2700.0 * 1.08, k_b=0.616e6 * 0.93,
                                           c_b=9050.0 * 0.92)
    rec = _record(params=bogie, seed=6, speed=120.0, length=1000.0)
    rec = replace(rec, speed_kmh=120.0 * 1.025)  # a logged speed 2.5 % high

    def healthy_ll(det):
        return det.log_likelihood([rec])[0][det.hypothesis_labels_ == "none"].max()

    search = healthy_ll(KalmanDetector(second_pass_delay="search").fit())
    # Here the search at the new bogie picks 1.017 of the model's delay, the record's is
    # 1.025 (the speed): the first pass's delay (1.025) wins, a strictly better fit.
    assert healthy_ll(KalmanDetector(second_pass_delay="profiled").fit()) > search
    with pytest.raises(ParameterError, match="second_pass_delay"):
        KalmanDetector(second_pass_delay="best").fit()


def test_severity_is_relative_to_the_bogie_own_damping():
    """All dampers 8 % above the model's c_b, damper 12 at half of that: 0.5 of the
    bogie's own c_b, not 0.54 of the model's."""
    damping = {"11": 1.08, "12": 0.5 * 1.08, "21": 1.08, "22": 1.08}
    rec = _record(DamperState(damping, allow_above_one=True), seed=6, length=1000.0)
    # The nuisance design alone (track and sensor at the model's): levels are fractions
    # of the bogie's own c_b.
    det = KalmanDetector(delay_range=0.0, profile_track=False).fit()
    assert det.predict([rec])[0] == "12"
    assert det.remaining_fraction([rec], ["12"])[0] == pytest.approx(0.5, abs=0.025)
    # With the track and sensor profiled too, their best healthy fit takes up a little
    # of the damping change (0.53 here): within 0.035 of the bogie's own 0.5.
    default = KalmanDetector().fit()
    assert default.predict([rec])[0] == "12"
    assert default.remaining_fraction([rec], ["12"])[0] == pytest.approx(0.5, abs=0.035)


def test_fit_on_healthy_records_learns_the_margin():
    recs = [_record(seed=s) for s in (31, 32, 33)]
    failed = _record(DamperState({"22": 0.0}), seed=34)
    det = KalmanDetector(false_alarm_rate=0.01, gap_sigmas=0.0).fit([*recs, failed],
                                                                     ["none"] * 3 + ["22"])
    assert det.n_training_records_ == 3
    ll = det.log_likelihood(recs)
    labels = det.hypothesis_labels_
    step = round(FS / det.max_fs)
    n = np.array([math.ceil(r.n_samples / step) - math.ceil(r.analysis_start * FS / step - 1e-9)
                  for r in recs])
    gaps = (ll[:, labels != "none"].max(axis=1) - ll[:, labels == "none"].max(axis=1)) / n
    assert det.margin_ == pytest.approx(gaps.max())  # 3 records: the 99 % point is the largest
    assert KalmanDetector(margin=0.01).fit().margin_ == 0.01
    # Without records: the point set's own margin (test_detectors_point_margins.py).
    # The decision at 0.5 is "the best fault beats healthy by more than margin_".
    scores = det.class_scores(recs)
    np.testing.assert_array_equal(1 - scores[:, 0] >= 0.5, gaps >= det.margin_ - 1e-12)


def test_batch_standard_error_of_a_correlated_sum():
    """Against the closed forms: white noise, sd sqrt(n); AR(1) with coefficient rho,
    sd sqrt(n (1 + rho) / (1 - rho)) (its long-run variance)."""
    from damperwatch.detectors.kalman import _batch_se

    rng = np.random.default_rng(0)
    n, rho = 16000, 0.8
    white = [_batch_se(rng.standard_normal(n)) / math.sqrt(n) for _ in range(40)]
    assert np.mean(white) == pytest.approx(1.0, rel=0.1)
    ar = []
    for _ in range(40):
        e = rng.standard_normal(n) * math.sqrt(1 - rho**2)
        x = scipy.signal.lfilter([1.0], [1.0, -rho], e)
        ar.append(_batch_se(x) / math.sqrt(n * (1 + rho) / (1 - rho)))
    assert np.mean(ar) == pytest.approx(1.0, rel=0.1)


def test_fault_needs_a_lead_beyond_its_standard_error():
    """The decision at 0.5: the best fault leads the healthy bogie by more than
    margin_ plus gap_sigmas standard errors of that lead, per sample."""
    recs = [_record(seed=35), _record(DamperState({"11": 0.6}), seed=36)]
    det = KalmanDetector(gap_sigmas=3.0).fit()
    evidence = det._scored(recs)
    prof = evidence.details
    cls = det._class_ll(prof.ll) / prof.n[:, None]
    gap = cls[:, 1:].max(axis=1) - cls[:, 0]
    assert np.all(prof.gap_se > 0)
    need = det.margin_ + 3.0 * prof.gap_se / prof.n
    np.testing.assert_array_equal(1 - evidence.classes[:, 0] >= 0.5, gap >= need - 1e-12)
    assert list(det._decide(evidence.classes)) == ["none", "11"]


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
    assert abs(detector.remaining_fraction([rec], label)[0] - 0.5) < 0.05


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
    with pytest.raises(ParameterError, match="1 - tolerance - mismatch"):
        KalmanDetector(levels=(0.0, 0.92)).fit()
    with pytest.raises(ParameterError, match="false_alarm_rate"):
        KalmanDetector(false_alarm_rate=0.0).fit()
    with pytest.raises(ParameterError, match="wavelength_min"):
        KalmanDetector(wavelength_min=0.0).fit()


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
    assert len(fitted.hypothesis_labels_) == 1 + 4 * 2
    # The levels tile the failed range [0, 0.5]: [0, 0.25] and [0.25, 0.5].
    np.testing.assert_allclose(fitted.hypothesis_intervals_[1:3], [[0.0, 0.25], [0.25, 0.5]])


# one evidence pass, nothing cached between calls ------------------------------------------

def test_records_reusing_one_buffer_get_their_own_verdicts(detector):
    """Record B is built in the very array record A used (same id, same speed, fs and
    lead-in): B must be scored on its own data, not handed A's verdict."""
    healthy = _record(seed=41)
    failed = _record(DamperState({"21": 0.0}), seed=42)
    buffer = healthy.accelerations.copy()
    a = Record(buffer, healthy.fs, healthy.channels, healthy.speed_kmh, healthy.analysis_start)
    verdict_a = detector.detect([a])[0]
    del a
    buffer[...] = failed.accelerations  # B occupies A's address
    b = Record(buffer, failed.fs, failed.channels, failed.speed_kmh, failed.analysis_start)
    assert id(b.accelerations) == id(buffer)
    verdict_b = detector.detect([b])[0]
    assert verdict_a.damper == "none" and verdict_b.damper == "21"
    assert verdict_b.remaining_fraction < 0.1 < verdict_a.remaining_fraction


def test_detect_scans_each_record_once(monkeypatch):
    det = KalmanDetector().fit()
    calls = []
    scan = KalmanDetector._scan

    def counted(self, records):
        calls.append(len(records))
        return scan(self, records)

    monkeypatch.setattr(KalmanDetector, "_scan", counted)
    recs = [_record(seed=43), _record(DamperState({"12": 0.2}), seed=44)]
    verdicts = det.detect(recs)
    assert calls == [2]  # one pass gives class scores and severity together
    assert [v.damper for v in verdicts] == ["none", "12"]
    det.predict(recs)
    assert calls == [2, 2]  # and nothing is memoised between calls


# varying speed ---------------------------------------------------------------------------

def test_speed_segments_stay_within_their_band():
    from damperwatch.detectors.kalman import speed_segments

    trace = np.concatenate([np.full(300, 80.0), np.linspace(80, 120, 50), np.full(400, 120.0)])
    segs = speed_segments(trace, spread=0.02, min_samples=20)
    assert segs[0][0] == 0 and segs[-1][1] == trace.size
    assert all(b == a2 for (_, b), (a2, _) in itertools.pairwise(segs))  # contiguous
    for a, b in segs:
        assert b - a >= 20 or len(segs) == 1
    # The two plateaus are segments of their own, a constant trace is one segment.
    assert (0, 300) in [(a, min(b, 300)) for a, b in segs] and segs[-1][1] - segs[-1][0] >= 400
    assert speed_segments(np.full(100, 90.0)) == [(0, 100)]


def _two_speed_record(damper, seed):
    """80 km/h then 120 km/h: two runs of one bogie joined, with their speed trace."""
    slow, fast = (_record(damper, seed=seed + k, speed=v, length=500.0)
                  for k, v in enumerate((80.0, 120.0)))
    acc = np.hstack([slow.accelerations, fast.accelerations])
    trace = np.concatenate([np.full(slow.n_samples, 80.0), np.full(fast.n_samples, 120.0)])
    return Record(acc, FS, slow.channels, float(trace.mean()), slow.analysis_start,
                  speed_trace=trace)


def test_a_varying_speed_is_scored_segment_by_segment(detector):
    healthy = _two_speed_record(None, seed=51)
    failed = _two_speed_record(DamperState({"21": 0.2}), seed=53)
    verdicts = detector.detect([healthy, failed])
    assert [v.damper for v in verdicts] == ["none", "21"]
    assert abs(verdicts[1].remaining_fraction - 0.2) < 0.1
    # Scored as one run at the mean speed (100 km/h), the faulty record's evidence is
    # weaker than segment by segment: the bank then models neither speed.
    plain = Record(failed.accelerations, FS, failed.channels, failed.speed_kmh,
                   failed.analysis_start)
    seg, one = detector.log_likelihood([failed]), detector.log_likelihood([plain])
    assert seg.max() > one.max()
