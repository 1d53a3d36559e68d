"""Exact discretisation of the Kalman bank's models: Van Loan's process noise against
closed forms, a quadrature of its defining integral and the discrete Lyapunov identity;
the likelihoods no longer follow the rounding of the stationary covariance."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from damperwatch.detectors import kalman
from damperwatch.detectors.discretise import discretise
from damperwatch.detectors.kalman import FilterModel, steady_state_filter
from damperwatch.detectors.shaping import track_input_model
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import (
    POINTS,
    BogieParameters,
    DamperState,
    TrackSettings,
    simulate,
    state_space,
)
from damperwatch.simulators.simulate import kmh_to_ms

PTS = ("B11", "B12", "B21", "B22")


def _bank_model(damper: DamperState, fs: float, speed: float = 120.0):
    """The continuous bank model in its scaled states, built the plain way: A~, W~,
    the stationary covariance P~ (unit diagonal) and the discrete F, H, Q of the bank."""
    p = BogieParameters()
    ss = state_space(p, damper)
    track = track_input_model(kmh_to_ms(speed), 1.4e-3, 0.7e-3, 2 * p.a_b, 6, 3.0, 4)
    nb, nt = ss.A.shape[0], track.A.shape[0]
    A = np.block([[ss.A, ss.B @ track.E], [np.zeros((nt, nb)), track.A]])
    G = np.vstack([np.zeros((nb, 2)), track.G])
    W = G @ track.Qc @ G.T
    P = scipy.linalg.solve_continuous_lyapunov(A, -W)
    s = np.sqrt(np.diag(P))
    As, Ws = A * s[None, :] / s[:, None], W / s[:, None] / s[None, :]
    F, H, Q = kalman._noise_free_model.__wrapped__(p, damper, speed, fs, PTS, 1.4e-3, 0.7e-3,
                                                   6, 3.0, 4, 1.0)
    return As, Ws, F, H, Q


def _lyapunov_refined(A, W):
    """Stationary covariance with one step of iterative refinement (the bank's model is
    far from normal: the plain solve leaves a residual about 1e-6 of A P)."""
    P = scipy.linalg.solve_continuous_lyapunov(A, -W)
    P = 0.5 * (P + P.T)
    dP = scipy.linalg.solve_continuous_lyapunov(A, -(A @ P + P @ A.T + W))
    return P + 0.5 * (dP + dP.T)


def test_scalar_model_matches_the_closed_form():
    # dx/dt = a x + w: F = e^{a dt}, Q = w (e^{2 a dt} - 1) / (2 a).
    a, w, dt = -3.0, 2.0, 0.1
    F, Q = discretise(np.array([[a]]), np.array([[w]]), dt)
    np.testing.assert_allclose(F, [[np.exp(a * dt)]], rtol=1e-14)
    np.testing.assert_allclose(Q, [[w * np.expm1(2 * a * dt) / (2 * a)]], rtol=1e-13)


def _small_model():
    # A 5 Hz oscillator (damping ratio 0.1) driven by a first-order filtered noise and a
    # fast real mode: complex and real modes, a non-normal coupling.
    om, z = 2 * np.pi * 5.0, 0.1
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-om**2, -2 * z * om, om**2, 0.0],
                  [0.0, 0.0, -8.0, 50.0],
                  [0.0, 0.0, 0.0, -300.0]])
    W = np.zeros((4, 4))
    W[2, 2], W[3, 3], W[2, 3] = 3.0, 40.0, 1.5
    W[3, 2] = W[2, 3]
    return A, W


@pytest.mark.parametrize("dt", [1e-3, 1e-2, 5e-2, 0.1])  # 0.1: e^{300 dt} = 1e13
def test_small_model_noise_is_the_quadrature_of_its_integral(dt):
    A, W = _small_model()
    F, Q = discretise(A, W, dt)
    ref, _ = scipy.integrate.quad_vec(
        lambda t: scipy.linalg.expm(A * t) @ W @ scipy.linalg.expm(A * t).T, 0.0, dt,
        epsabs=0.0, epsrel=1e-13)
    np.testing.assert_allclose(Q, ref, rtol=0, atol=1e-11 * np.abs(ref).max())
    np.testing.assert_allclose(F, scipy.linalg.expm(A * dt), rtol=0, atol=1e-13)
    # Stationary covariance of the continuous model = that of the discrete one.
    P = scipy.linalg.solve_continuous_lyapunov(A, -W)
    np.testing.assert_allclose(F @ P @ F.T + Q, P, rtol=0, atol=1e-12 * np.abs(P).max())


@pytest.mark.parametrize("fs", [100.0, 1000.0])
def test_bank_model_noise_is_symmetric_positive_semidefinite(fs):
    _, _, _, _, Q = _bank_model(DamperState({"21": 0.4}), fs)
    np.testing.assert_array_equal(Q, Q.T)
    ev = np.linalg.eigvalsh(Q)
    assert ev[0] >= -1e-12 * ev[-1], ev[0] / ev[-1]


def test_bank_model_against_quadrature_modes_and_stationary_covariance():
    As, Ws, F, _, Q = _bank_model(DamperState({"12": 0.0}), 100.0)
    dt = 0.01
    # F: the modal form V e^{Lambda dt} V^-1 (eigenvector condition number ~7e5).  An
    # unbalanced exponential of the unscaled model misses it by 2e-5.
    lam, V = np.linalg.eig(As)
    np.testing.assert_allclose(F, ((V * np.exp(lam * dt)) @ np.linalg.inv(V)).real,
                               rtol=0, atol=1e-7)
    # Q: an adaptive quadrature of int_0^dt e^{A s} W e^{A' s} ds.
    ref, _ = scipy.integrate.quad_vec(
        lambda t: scipy.linalg.expm(As * t) @ Ws @ scipy.linalg.expm(As * t).T, 0.0, dt,
        epsabs=1e-15, epsrel=1e-12)
    np.testing.assert_allclose(Q, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    # P = F P F' + Q, P from the continuous Lyapunov equation: to that solution's own
    # accuracy on this far-from-normal model (a few 1e-6 after one refinement step).
    P = _lyapunov_refined(As, Ws)
    np.testing.assert_allclose(F @ P @ F.T + Q, P, rtol=0, atol=2e-5)


def _log_likelihood(damper, y, fs, perturb=None, monkeypatch=None):
    """Profiled log-likelihood per sample of one steady-state filter on ``y``, the
    stationary covariance optionally perturbed (through the Lyapunov solver)."""
    if perturb is not None:
        solve = scipy.linalg.solve_continuous_lyapunov
        if perturb == "split":  # the same equation solved as the sum of two
            def perturbed(A, B):
                return solve(A, B / 3) + solve(A, 2 * B / 3)
        else:
            rng = np.random.default_rng(0)

            def perturbed(A, B):
                P = solve(A, B)
                E = rng.uniform(-1.0, 1.0, P.shape)
                return P * (1.0 + perturb * (E + E.T))
        monkeypatch.setattr(scipy.linalg, "solve_continuous_lyapunov", perturbed)
    try:
        F, H, Q = kalman._noise_free_model.__wrapped__(BogieParameters(), damper, 120.0, fs,
                                                       PTS, 1.4e-3, 0.7e-3, 6, 3.0, 4, 1.0)
    finally:
        if perturb is not None:
            monkeypatch.undo()
    m = len(PTS)
    filt = steady_state_filter.__wrapped__(
        FilterModel(F=F, H=H, Q=Q, R=0.02**2 * np.eye(m), dt=1.0 / fs))
    nu = filt.innovations(y)
    alpha = np.einsum("in,ij,jn->", nu, np.linalg.inv(filt.S), nu) / (m * nu.shape[1])
    return -0.5 * (m * np.log(2 * np.pi * alpha) + filt.logdet_S + m)


@pytest.mark.parametrize("perturb", ["split", 1e-10])
def test_likelihood_does_not_follow_the_rounding_of_the_stationary_covariance(perturb,
                                                                              monkeypatch):
    """The stationary covariance only scales the states now: changed within its own
    accuracy (about 1e-6 of its largest entry on this model), by solving the same
    equation as a sum of two or by a relative 1e-10, the likelihood per sample stays
    within 1e-7 (the rest of the chain, Riccati and modal form, leaves about 1e-8).
    With Q = P - F P F' it moved by 1e-6 (split) and 1e-3 (1e-10) on the fault
    hypothesis and the filter diverged at 1e-7."""
    rec = simulate(120.0, None, None, seed=3, fs=100.0,
                   track=TrackSettings(length=500.0, sigma=1.4e-3, synthesis="gaussian"))
    y = rec.accelerations[[POINTS.index(p) for p in PTS]]
    for damper in (DamperState(), DamperState({"21": 0.4})):
        ll = _log_likelihood(damper, y, 100.0)
        moved = _log_likelihood(damper, y, 100.0, perturb, monkeypatch)
        assert abs(moved - ll) <= 1e-7, (damper, moved - ll)


def test_bad_shapes_and_step_are_named():
    A, W = _small_model()
    with pytest.raises(ParameterError, match="W must have the shape of A"):
        discretise(A, W[:3, :3], 0.01)
    with pytest.raises(ParameterError, match="square"):
        discretise(A[:3], W, 0.01)
    with pytest.raises(ParameterError, match="dt must be a positive"):
        discretise(A, W, 0.0)
