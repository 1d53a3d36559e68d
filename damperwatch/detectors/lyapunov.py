"""Lyapunov and Stein equations as scipy solves them, without its per-call overhead.

The Kalman bank (:mod:`damperwatch.detectors.kalman`) solves two of these per
model, about 170 per record: the continuous Lyapunov equation that scales a
model's states, and the Stein equation of the Riccati solver's Newton step
(:mod:`damperwatch.detectors.riccati`).  The bank's likelihoods follow
rounding-level changes of a model (see ``kalman._noise_free_model``), so these
run scipy's own algorithm, the very same LAPACK and BLAS calls on the same
operands (Bartels-Stewart: ``gees`` and ``trsyl``; the Stein equation by
scipy's bilinear transformation), and give its results bit for bit (tested
against scipy).  What they leave out is the validation, the batch dispatch
and the workspace query that scipy repeats on every call: 0.2-0.3 ms of a
1-1.2 ms solve for the bank's 47 states.  Real float64 matrices only.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.linalg import inv  # scipy's _solvers uses numpy's inv (numpy's LAPACK)

from damperwatch.exceptions import ParameterError

__all__ = ["continuous_lyapunov", "stein"]

_gees, _trsyl = scipy.linalg.lapack.dgees, scipy.linalg.lapack.dtrsyl
#: ``gees``'s optimal workspace by matrix order: what scipy.linalg.schur asks LAPACK for
#: on every call (the same size, so the same blocking and the same bits).
_LWORK: dict[int, int] = {}


def _no_sort(x, y=None):
    return None


def _real_schur(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.linalg.schur(a, output="real")``: quasi-triangular ``T`` and orthogonal ``Z``."""
    n = a.shape[0]
    lwork = _LWORK.get(n)
    if lwork is None:
        lwork = _LWORK[n] = int(_gees(_no_sort, a, lwork=-1)[-2][0].real)
    result = _gees(_no_sort, a, lwork=lwork, overwrite_a=False, sort_t=0)
    if result[-1] != 0:
        raise scipy.linalg.LinAlgError(f"Schur form not found (gees info {result[-1]})")
    return result[0], result[-3]


def _check(a: np.ndarray, q: np.ndarray) -> None:
    if a.ndim != 2 or a.shape[0] != a.shape[1] or q.shape != a.shape:
        raise ParameterError(f"expected two square matrices of one shape, got {a.shape} and "
                             f"{q.shape}")
    if a.dtype != np.float64 or q.dtype != np.float64:
        raise ParameterError(f"expected float64 matrices, got {a.dtype} and {q.dtype}")
    if not (np.isfinite(a).all() and np.isfinite(q).all()):
        raise ParameterError("the matrices must be finite")


def continuous_lyapunov(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Solve ``a X + X a' = q``: :func:`scipy.linalg.solve_continuous_lyapunov`, bit for bit.

    Parameters
    ----------
    a, q : ndarray, shape (n, n), float64

    Returns
    -------
    ndarray, shape (n, n)

    Raises
    ------
    ParameterError
        If the shapes do not match, the matrices are not float64 or not finite.
    """
    _check(a, q)
    r, u = _real_schur(a)
    f = u.conj().T.dot(q.dot(u))
    y, scale, info = _trsyl(r, r, f, tranb="T")
    if info < 0:
        raise scipy.linalg.LinAlgError(f"trsyl: illegal value in argument {-info}")
    y *= scale
    return u.dot(y).dot(u.conj().T)


def stein(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Solve ``a X a' - X + q = 0``: :func:`scipy.linalg.solve_discrete_lyapunov`, bit for bit.

    From 10 states on by scipy's bilinear transformation to a continuous
    equation (scipy's choice there); below, scipy's own direct solve.

    Parameters
    ----------
    a, q : ndarray, shape (n, n), float64

    Returns
    -------
    ndarray, shape (n, n)

    Raises
    ------
    ParameterError
        If the shapes do not match, the matrices are not float64 or not finite.
    """
    _check(a, q)
    if a.shape[0] < 10:
        return scipy.linalg.solve_discrete_lyapunov(a, q)
    eye = np.eye(a.shape[0])
    aH = a.conj().transpose()
    aHI_inv = inv(aH + eye)
    b = np.dot(aH - eye, aHI_inv)
    c = 2 * np.dot(np.dot(inv(a + eye), q), aHI_inv)
    return continuous_lyapunov(b.conj().transpose(), -c)
