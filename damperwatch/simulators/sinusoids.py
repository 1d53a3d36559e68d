"""Sums of equally spaced sinusoids on a uniform grid, by chirp-z transform.

Both the track profile (wavenumbers ``Omega_p`` over positions) and the
steady-state response (frequencies ``omega_p = V Omega_p`` over time) are sums
``Re sum_p c_p exp(i k_p s_m)`` with ``k_p = k_0 + p dk`` and ``s_m = s_0 + m ds``.
Directly that costs ``P x n`` complex exponentials; as a chirp-z transform it
costs a few FFTs of length ``n + P``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import scipy.signal

__all__ = ["cosine_sum"]

#: Largest phase error [rad] accepted from the chirp ``exp(i dk ds m^2 / 2)``,
#: whose floating-point error grows as ``eps * m^2 * dk ds``.
_MAX_CHIRP_PHASE_ERROR = 1e-11


@lru_cache(maxsize=32)
def _chirp_z(n_terms: int, block: int, step: float) -> scipy.signal.CZT:
    """The transform ``X_m = sum_p d_p exp(i p step m)``, m < block (cached)."""
    return scipy.signal.CZT(n_terms, m=block, w=np.exp(1j * step))


@lru_cache(maxsize=32)
def _carrier(phase_step: float, block: int) -> np.ndarray:
    """``exp(i phase_step m)`` for m < block (cached, read-only)."""
    out = np.exp(1j * phase_step * np.arange(block))
    out.flags.writeable = False
    return out


def cosine_sum(coeffs: np.ndarray, k: np.ndarray, s0: float, ds: float, n: int) -> np.ndarray:
    """``Re sum_p coeffs[r, p] exp(i k_p (s0 + m ds))`` for m = 0 .. n-1.

    Parameters
    ----------
    coeffs : ndarray, shape (rows, P), complex
        Complex amplitudes, one row per signal.
    k : ndarray, shape (P,)
        Equally spaced angular frequencies (rad/m or rad/s, matching ``s``).
    s0, ds : float
        Grid start and spacing (m or s).
    n : int
        Number of grid points.

    Returns
    -------
    ndarray, shape (rows, n)
    """
    coeffs = np.atleast_2d(coeffs)
    if n <= 0:
        return np.zeros((coeffs.shape[0], 0))
    step = (k[1] - k[0]) * ds if k.size > 1 else 0.0
    limit = math.sqrt(_MAX_CHIRP_PHASE_ERROR / (2.2e-16 * abs(step) + 1e-300))
    block = int(min(n, max(256, limit)))
    n_blocks = -(-n // block)
    starts = s0 + ds * block * np.arange(n_blocks)
    # Coefficients of each block (rows, blocks, P), shifted to the block's start.
    d = coeffs[:, None, :] * np.exp(1j * np.outer(starts, k))[None]
    sums = _chirp_z(k.size, block, step)(d, axis=-1) * _carrier(k[0] * ds, block)
    return sums.real.reshape(coeffs.shape[0], -1)[:, :n]
