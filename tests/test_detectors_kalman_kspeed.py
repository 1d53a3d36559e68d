"""The cheaper Riccati solution of round kspeed: the same filter, as accurate.

The Newton (Kleinman) step after the doubling is now a squared Smith sum for the
correction instead of scipy's Stein solver for the whole solution; the doubling
stops once it has converged quadratically instead of one step later.  References
here are independent of that code: scipy's bilinear Stein solver (Kleinman's step
as first written), the Stein equation itself, the Riccati residual, and a doubling
run until it changes nothing.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from damperwatch.detectors import riccati
from damperwatch.detectors.kalman import filter_model
from damperwatch.detectors.riccati import solve_riccati
from damperwatch.simulators import BogieParameters, DamperState

PTS = ("B11", "B12", "B21", "B22")


def _model(speed: float, damper: DamperState):
    return filter_model(BogieParameters(), damper, speed, 100.0, PTS, 1.4e-3, 0.7e-3, 0.02,
                        6, 3.0, 4)


def _residual(m, P: np.ndarray) -> float:
    F, H, Q, R = m.F, m.H, m.Q, m.R
    res = F @ P @ F.T - F @ P @ H.T @ np.linalg.solve(H @ P @ H.T + R, H @ P @ F.T) + Q - P
    return float(np.abs(res).max() / np.abs(P).max())


def _doubling_only(m) -> np.ndarray:
    """The solver's doubling without its Newton step (the step made an identity)."""
    orig = riccati._newton_step
    try:
        riccati._newton_step = lambda F, H, Q, R, X: X
        return solve_riccati(m.F, m.H, m.Q, m.R)
    finally:
        riccati._newton_step = orig


@pytest.mark.parametrize("speed, damper", [(60.0, DamperState()),
                                           (140.0, DamperState({"12": 0.0})),
                                           (112.0, DamperState({"21": 0.7}))])
def test_newton_step_is_kleinmans_step_and_as_accurate(speed, damper):
    m = _model(speed, damper)
    X = _doubling_only(m)
    new = riccati._newton_step(m.F, m.H, m.Q, m.R, X)
    assert np.all(np.isfinite(new))
    # Kleinman's step by scipy's Stein solver (the solver before round kspeed).
    L = m.F @ X @ m.H.T @ np.linalg.inv(m.H @ X @ m.H.T + m.R)
    Acl, C = m.F - L @ m.H, L @ m.R @ L.T + m.Q
    old = scipy.linalg.solve_discrete_lyapunov(Acl, C)
    old = 0.5 * (old + old.T)
    scale = np.abs(old).max()
    # Residuals can only be evaluated to about eps ||Acl||^2 |X| (the closed loop is far
    # from normal: ||Acl||_2 = 1e4 to 9e4 in the scaled states), so that is the floor:
    # both equations satisfied within three times it.  The doubling alone is above it
    # (1.6e-5 of |X| at 60 km/h against a floor of 7.7e-7; 1.3e-7 against 1e-8 at 140).
    floor = 3 * np.finfo(float).eps / 2 * np.linalg.norm(Acl, 2) ** 2
    stein = np.abs(new - Acl @ new @ Acl.T - C).max() / np.abs(new).max()
    assert stein < floor  # Kleinman's Stein equation X_new = Acl X_new Acl' + C
    assert _residual(m, new) < floor  # the Riccati equation
    assert _residual(m, X) > floor  # (the step was needed)
    # Equal to the scipy step at the Riccati equation's conditioning floor.
    np.testing.assert_allclose(new, old, rtol=0, atol=1e-5 * scale)


def test_doubling_stops_when_the_next_step_would_change_nothing():
    """The quadratic-convergence stop gives the solution of a doubling run to the end."""
    m = _model(140.0, DamperState({"22": 0.4}))
    orig = riccati._newton_step
    try:
        riccati._newton_step = lambda F, H, Q, R, X: X
        early = solve_riccati(m.F, m.H, m.Q, m.R)
        # tol 1e-300: only a step that changes nothing stops it.
        full = solve_riccati(m.F, m.H, m.Q, m.R, tol=1e-300)
    finally:
        riccati._newton_step = orig
    np.testing.assert_allclose(early, full, rtol=0, atol=1e-13 * np.abs(full).max())
    closed = m.F - m.F @ early @ m.H.T @ np.linalg.solve(m.H @ early @ m.H.T + m.R, m.H)
    assert np.abs(np.linalg.eigvals(closed)).max() < 1.0  # the stabilising solution
