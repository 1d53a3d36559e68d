"""Steady-state Kalman filter covariance: the discrete algebraic Riccati equation.

Used by the Kalman bank (:mod:`damperwatch.detectors.kalman`) once per model,
about fifty models per record, so its cost is the bank's: each step is a few
n x n products and one LU factorisation (n = 47 for the default bank).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from damperwatch.detectors.lyapunov import stein

__all__ = ["solve_riccati"]


def solve_riccati(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
                  tol: float = 1e-13, max_iter: int = 64) -> np.ndarray:
    """Steady-state prior covariance of the Kalman filter: the stabilising solution of

        P = F P F' - F P H' (H P H' + R)^-1 H P F' + Q,

    by the structured doubling algorithm (Chu, Fan, Lin 2005; quadratic
    convergence, each step one n x n inverse and seven n x n products) and
    one Newton (Kleinman) step, falling back on
    :func:`scipy.linalg.solve_discrete_are` if the doubling does not converge.
    Several times faster than that Schur method for these models, and it does
    not share its failure on ill-conditioned pencils (``ordqz`` "reordering
    failed", seen at 112 km/h with damper 21 at 0.7).

    Parameters
    ----------
    F : ndarray, shape (n, n)
    H : ndarray, shape (m, n)
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m, m)
    tol : float
        Relative change of the iterate at which the doubling stops.
    max_iter : int
        Most doubling steps before falling back on scipy.

    Returns
    -------
    ndarray, shape (n, n)
    """
    n = F.shape[0]
    A = F.T.copy()
    G = H.T @ np.linalg.solve(R, H)
    X = Q.copy()
    eye = np.eye(n)
    getrf, getri = scipy.linalg.lapack.dgetrf, scipy.linalg.lapack.dgetri
    for _ in range(max_iter):
        # W^-1 of W = I + G X by LU and dgetri, then products: for n = 47, OpenBLAS's
        # triangular solves with 2 n right-hand sides take twice as long.
        lu, piv, info = getrf(eye + G @ X)
        Wi, info_i = getri(lu, piv) if info == 0 else (None, 1)
        if info_i != 0:
            break
        WA = Wi @ A
        X_new = X + A.T @ X @ WA
        done = np.abs(X_new - X).max() <= tol * np.abs(X_new).max()
        if not (done and np.all(np.isfinite(X_new))):
            # The next step's G and A (not needed once X has converged).
            G = G + A @ (Wi @ G) @ A.T
            A = A @ WA
            X = X_new
            continue
        # One Newton (Kleinman) step, a Stein equation with the closed loop: the
        # doubling's residual falls about fivefold (checked in extended precision).
        # By Schur's method: a squared Smith sum, three times cheaper, loses that
        # gain to the rounding in the closed loop's powers.  scipy's solver, bit for
        # bit, without its per-call checks (lyapunov.py).
        X = X_new
        L = F @ X @ H.T @ np.linalg.inv(H @ X @ H.T + R)
        X = stein(F - L @ H, L @ R @ L.T + Q)
        return 0.5 * (X + X.T)
    X = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    return 0.5 * (X + X.T)
