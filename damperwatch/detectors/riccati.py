"""Steady-state Kalman filter covariance: the discrete algebraic Riccati equation.

Used by the Kalman bank (:mod:`damperwatch.detectors.kalman`) once per model,
about eighty new models per record, so its cost is the bank's: each step is a
few n x n products and one LU factorisation (n = 47 for the default bank).

The Newton (Kleinman) step after the doubling is a Stein equation with the
closed loop.  Since round kspeed it is solved for the correction ``D = X_new -
X``, ``D = Acl D Acl' + Res`` with ``Res`` the Riccati residual at the doubling's
``X``, by a squared Smith sum (``D += A D A'``, ``A = A^2``, 13-14 steps for
``|mu| = 0.998``), instead of scipy's bilinear Schur method for ``X_new``
itself: 2.5-3.5 times faster (0.5-0.8 ms against about 2 ms for n = 47 under
load), and as accurate, because the powers' rounding only touches the
correction (about 1e-5 of ``X`` at most): residual 1.1e-6 of ``|P|`` against
2.0e-6 (60 km/h, healthy), 1.3e-8 against 1.3e-8 (140 km/h, damper 12 at 0),
3.9e-8 against 3.3e-8 (112 km/h, damper 21 at 0.7); the doubling alone leaves
1.5e-5, 6.5e-8, 4.3e-7.  (A squared Smith sum for ``X_new`` itself, tried
before, lost the step's gain to that rounding.)
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["solve_riccati"]


def solve_riccati(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
                  tol: float = 1e-13, max_iter: int = 64) -> np.ndarray:
    """Steady-state prior covariance of the Kalman filter: the stabilising solution of

        P = F P F' - F P H' (H P H' + R)^-1 H P F' + Q,

    by the structured doubling algorithm (Chu, Fan, Lin 2005; quadratic
    convergence, each step one n x n inverse and seven n x n products), falling
    back on :func:`scipy.linalg.solve_discrete_are` if the doubling does not
    converge.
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
        Relative change of the iterate at which the doubling stops, or that
        the next step is predicted to make: once the changes fall
        quadratically (``d[k] <= min(d[k-1], sqrt(tol))``),
        ``d[k+1] ~ d[k]^3 / d[k-1]^2``.
        The bank's models take 15 steps, the last changing nothing
        (``d = 2e-6, 2e-12, 0``), so the prediction saves that step.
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
    last = np.inf
    for _ in range(max_iter):
        # W^-1 of W = I + G X by LU and dgetri, then products: for n = 47, OpenBLAS's
        # triangular solves with 2 n right-hand sides take twice as long.
        lu, piv, info = getrf(eye + G @ X)
        Wi, info_i = getri(lu, piv) if info == 0 else (None, 1)
        if info_i != 0:
            break
        WA, WG = Wi @ A, Wi @ G
        X_new = X + A.T @ X @ WA
        G = G + A @ WG @ A.T
        A = A @ WA
        change = np.abs(X_new - X).max() / np.abs(X_new).max()
        # Quadratic convergence seen (a small change, smaller than the last): the next
        # step's change is about change^3 / last^2.
        done = change <= tol or (change <= min(last, tol**0.5)
                                 and change**3 <= tol * last**2)
        last = change
        X = X_new
        if done and np.all(np.isfinite(X)):
            X = _newton_step(F, H, Q, R, X)
            if np.all(np.isfinite(X)):
                return X
            break
    X = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    return 0.5 * (X + X.T)


def _newton_step(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
                 X: np.ndarray, tol: float = 1e-15, max_iter: int = 64) -> np.ndarray:
    """One Newton (Kleinman) step from a near solution ``X``: ``X + D``, where the
    correction solves the Stein equation ``D = Acl D Acl' + Res`` with the closed
    loop ``Acl = F - L H`` of the gain ``L = F X H' (H X H' + R)^-1`` and ``Res``
    the Riccati residual at ``X`` (so ``X + D`` is the Stein solution with that
    closed loop, Kleinman's step), summed as ``D = sum_j Acl^j Res Acl'^j`` by
    squaring until a term is below ``tol`` of ``|X|``."""
    L = F @ X @ H.T @ np.linalg.inv(H @ X @ H.T + R)
    A = F - L @ H
    D = A @ X @ A.T + (L @ R @ L.T + Q) - X
    D = 0.5 * (D + D.T)
    floor = tol * np.abs(X).max()
    for _ in range(max_iter):
        term = A @ D @ A.T
        D += term
        if not np.abs(term).max() > floor:  # also stops on a non-finite term
            break
        A = A @ A
    X = X + D
    return 0.5 * (X + X.T)
