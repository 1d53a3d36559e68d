"""Box-constrained convex quadratic minimisation (bounded least squares).

The Kalman bank's nuisance profile (:mod:`damperwatch.detectors.kalman`) is,
in each majorise-minimise step, such a problem in about a dozen unknowns.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["box_qp"]


def box_qp(A: np.ndarray, u: np.ndarray, lower: np.ndarray, upper: np.ndarray,
            max_iter: int = 100) -> np.ndarray:
    """Minimise ``x'Ax / 2 + u'x`` over ``lower <= x <= upper`` (A symmetric PSD).

    Projected Newton with an epsilon-active set (Bertsekas 1982): each step
    solves the Newton system on the variables not held at a bound, then
    backtracks along the projected arc; where that does not descend (a
    singular A, as the redundant common + per-corner changes make it), a
    projected steepest-descent step is taken instead.  A few steps for these
    8-12 variables.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Symmetric positive semi-definite.
    u : ndarray, shape (n,)
    lower, upper : ndarray, shape (n,)
        Bounds, ``lower <= upper``.
    max_iter : int
        Most projected Newton steps.

    Returns
    -------
    ndarray, shape (n,)
        The minimiser (within the bounds).
    """
    n = u.size
    # np.minimum(np.maximum(.)) is np.clip's arithmetic at a fraction of its call cost;
    # these problems are small, so the calls are the cost (the bank makes ~50 a record).
    maximum, minimum = np.maximum, np.minimum
    x = minimum(maximum(np.zeros(n), lower), upper)

    def objective(z):
        return 0.5 * z @ A @ z + u @ z

    def search(x, f, g, d):
        s = 1.0
        while s > 1e-12:
            z = minimum(maximum(x + s * d, lower), upper)
            fz = objective(z)
            if fz <= f + 1e-4 * g @ (z - x):
                return z, fz
            s *= 0.5
        return x, f

    f = objective(x)
    ridge = 1e-10 * max(np.trace(A) / max(n, 1), 1e-300)
    width = float((upper - lower).min()) if n else 0.0
    span = float(np.abs(upper - lower).max()) if n else 0.0
    for _ in range(max_iter):
        g = A @ x + u
        step = x - minimum(maximum(x - g, lower), upper)
        if np.abs(step).max() <= 1e-13 * (np.abs(x).max() + span):
            break
        eps = min(math.sqrt(float(step @ step)), 1e-3 * width)  # np.linalg.norm's arithmetic
        move = ~(((x <= lower + eps) & (g > 0)) | ((x >= upper - eps) & (g < 0)))
        x_new, f_new = x, f
        if move.any():
            d = np.zeros(n)
            k = int(move.sum())
            Af = A[np.ix_(move, move)] if k < n else A.copy()
            Af.flat[::k + 1] += ridge  # Af + ridge I, the same sums
            d[move] = -np.linalg.solve(Af, g[move])
            x_new, f_new = search(x, f, g, d)
        if f_new >= f:
            curvature = float(g @ A @ g)
            x_new, f_new = search(x, f, g, -g * (float(g @ g) / curvature if curvature > 0
                                                  else 1.0))
        if f_new >= f:
            break
        x, f = x_new, f_new
    return x
