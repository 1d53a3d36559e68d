"""Exact discretisation of a linear model driven by white noise (Van Loan's method).

For ``dx/dt = A x + w`` with white noise of intensity ``W`` (``E[w(t) w(s)'] =
W delta(t - s)``), sampled every ``dt``:

    x[k+1] = F x[k] + w[k],   F = e^{A dt},
    Q = E[w[k] w[k]'] = int_0^dt e^{A s} W e^{A' s} ds,

an integral of positive semi-definite matrices, so ``Q`` is symmetric positive
semi-definite whatever ``A`` is.  Van Loan (1978, "Computing integrals involving
the matrix exponential", IEEE TAC 23(3)) gets both from one matrix exponential:

    expm([[-A, W], [0, A']] dt) = [[., F^-1 Q], [0, F']],

so ``F`` is the transposed lower-right block and ``Q = F @ (upper-right block)``.

Why not ``Q = P - F P F'`` from the stationary covariance ``P`` (the continuous
Lyapunov equation): that is the same matrix in exact arithmetic, but a
difference of two nearly equal matrices.  For the Kalman bank's bogie model in
its scaled states the Lyapunov solution is accurate to about 1e-6 of its
largest entry (the model is far from normal), ``Q``'s eigenvalues span fifteen
decades (two white noises, integrated over one step), and the difference left
``Q`` indefinite (smallest eigenvalue about -1e-4 of the largest) and at the
mercy of the solver's rounding.

Two precautions, both exact similarities or identities:

* Balancing.  In the bank's scaled states ``||A dt||`` is up to 1e7 (the wheel
  and contact states are stiff and the model far from normal) while its
  eigenvalues are at most 3400 rad/s; an exponential taken as it is loses
  about 1e-5 of ``F``.  A diagonal similarity
  (:func:`scipy.linalg.matrix_balance`: powers of two, so exact) brings the
  norm near the spectral radius.
* Short steps.  Van Loan's ``-A`` block grows like ``e^{|Re lambda| dt}`` for
  the fast modes, and ``Q`` is then a product that cancels (at ``dt = 0.1 s``
  a mode at -300 1/s leaves nothing right).  So the exponential is taken over
  ``h = dt / 2^k`` with ``||A h||_1 <= 1/2`` and the step doubled ``k`` times,
  ``Q(2h) = Q(h) + F(h) Q(h) F(h)'``, ``F(2h) = F(h)^2``: a sum of positive
  semi-definite terms, as the integral is.

For the bank's models ``F`` agrees with the modal ``V e^{Lambda dt} V^-1``
(measured 2e-9; the eigenvectors' condition number is 7e5) and ``Q`` with an
adaptive quadrature of the integral to 1e-12 of its largest entry; a scalar
model matches its closed form and a small stiff one the quadrature at steps up
to 0.1 s (``tests/test_detectors_discretise.py``).
Cost: about 1 ms for the bank's 47 states, as much again as the Lyapunov
equation that sets the scaling.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from damperwatch.exceptions import ParameterError

__all__ = ["discretise"]


def discretise(A: np.ndarray, W: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrix and process noise of a white-noise-driven model over one step.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Continuous state matrix [1/s].
    W : ndarray, shape (n, n)
        Intensity of the white noise driving the states, symmetric positive
        semi-definite [state units^2 / s].
    dt : float
        Sampling interval [s], > 0.

    Returns
    -------
    F : ndarray, shape (n, n)
        ``e^{A dt}``.
    Q : ndarray, shape (n, n)
        ``int_0^dt e^{A s} W e^{A' s} ds`` [state units^2], symmetrised (its
        asymmetry before is rounding, about 1e-15 of its largest entry).  Its
        eigenvalues are not clipped: the negative ones are rounding (a few
        1e-16 of the largest for the bank's models) and the Riccati solver
        takes them as they are.

    Raises
    ------
    ParameterError
        If the shapes do not match or ``dt`` is not positive and finite.
    """
    A = np.asarray(A, dtype=float)
    W = np.asarray(W, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ParameterError(f"A must be a square matrix, got shape {A.shape}")
    if W.shape != A.shape:
        raise ParameterError(f"W must have the shape of A, expected {A.shape} but found "
                             f"{W.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a positive time step [s], got {dt!r}")
    # Balance: a diagonal similarity (powers of two, so exact) that brings ||A|| near
    # its spectral radius; the steps below are taken in those coordinates.
    Ab, (d, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    Wb = W / d[:, None] / d[None, :]
    # Van Loan's -A block grows like e^{|Re lambda| h} for the fast modes and Q is a
    # product with e^{A h}: cancellation unless h is short.  So take it over
    # h = dt / 2^k with ||A h||_1 <= 1/2 and double: Q(2h) = Q(h) + F(h) Q(h) F(h)',
    # F(2h) = F(h)^2 (a sum of positive semi-definite terms, like the integral).
    norm = np.linalg.norm(Ab, 1) * dt
    k = int(np.ceil(np.log2(norm / 0.5))) if norm > 0.5 else 0
    h = dt / 2.0**k
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -Ab * h
    M[:n, n:] = Wb * h
    M[n:, n:] = Ab.T * h
    E = scipy.linalg.expm(M)
    F = np.ascontiguousarray(E[n:, n:].T)
    Q = F @ E[:n, n:]
    Q = 0.5 * (Q + Q.T)
    for _ in range(k):
        Q += F @ Q @ F.T
        Q = 0.5 * (Q + Q.T)
        F = F @ F
    return d[:, None] * F / d[None, :], d[:, None] * Q * d[None, :]
