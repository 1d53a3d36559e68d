"""Sums of equally spaced sinusoids on a uniform grid, by one chirp-z transform per row.

Both the track profile (wavenumbers ``Omega_p`` over positions) and the
steady-state response (frequencies ``omega_p = V Omega_p`` over time) are sums
``Re sum_p c_p exp(i k_p s_m)`` with ``k_p = k_0 + p dk`` and ``s_m = s_0 + m ds``.
Directly that costs ``P x n`` complex exponentials; as a chirp-z transform
(Bluestein: ``p m = (p^2 + m^2 - (m - p)^2) / 2`` turns the sum into a
convolution) it costs two FFTs of length ``L >= n + P - 1`` per row.

Everything that depends only on the grid -- the FFT of the chirp kernel and the
output chirp times the carrier ``exp(i k_0 ds m)`` -- is cached, so a record of
the same speed reuses it and pays for the two FFTs of its own rows only.

Accuracy.  The chirp phases ``delta j^2 / 2`` (``delta = dk ds``) are computed
from exact integer squares, so their absolute error is ``eps |delta| j^2 / 2``
(about 5e-11 rad for a 2 km record at 60 km/h, 500 Hz): a relative error of
the sums far below float32 resolution (6e-8).  The FFT round-off adds about
``eps log2 L`` of the rows' RMS.  :func:`cosine_sum_direct` is the plain
summation the tests compare with.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["BLOCK_FFT_LENGTH", "cosine_sum", "cosine_sum_direct", "fft_length"]


@lru_cache(maxsize=64)
def fft_length(target: int) -> int:
    """Smallest ``2^a 3^b 5^c >= target``: an FFT length pocketfft handles fastest.

    Parameters
    ----------
    target : int
        Minimum length, >= 1.
    """
    best = 1 << max(0, (int(target) - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            n = p35
            while n < target:
                n *= 2
            best = min(best, n)
            p35 *= 3
        p5 *= 5
    return best


#: FFT length of one block: small enough to stay in cache, long enough that the
#: ``P - 1`` samples of overlap each block wastes are a few per cent.
BLOCK_FFT_LENGTH = 4096


@lru_cache(maxsize=16)
def _plan(n_terms: int, block: int, step: float, carrier_step: float
          ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """Grid-only parts of the transform of one block (cached, read-only arrays).

    Returns ``(L, pre, kernel_fft, post)``: ``pre[p] = w^(p^2/2)`` (P,), the FFT
    of ``w^(-j^2/2)`` laid out circularly for j in ``-(P-1) .. block-1`` (L,),
    and ``post[m] = w^(m^2/2) exp(i carrier_step m)`` (block,), ``w = exp(i step)``.
    """
    length = fft_length(block + n_terms - 1)
    j = np.arange(max(block, n_terms), dtype=np.int64)
    half_sq = (j * j).astype(float) * 0.5  # j^2 exact in float64 up to j = 9e7
    kernel = np.zeros(length, dtype=complex)
    kernel[:block] = np.exp(-1j * step * half_sq[:block])
    if n_terms > 1:
        kernel[length - n_terms + 1:] = np.exp(-1j * step * half_sq[n_terms - 1:0:-1])
    pre = np.exp(1j * step * half_sq[:n_terms])
    post = np.exp(1j * (step * half_sq[:block] + carrier_step * j[:block]))
    kernel_fft = np.fft.fft(kernel)
    for array in (pre, kernel_fft, post):
        array.flags.writeable = False
    return length, pre, kernel_fft, post


def _ifft_in_place(x: np.ndarray) -> np.ndarray:
    """Inverse FFT along the last axis, into ``x`` where numpy can (>= 2.0)."""
    try:
        return np.fft.ifft(x, axis=-1, out=x)
    except TypeError:  # numpy < 2.0: no ``out``
        return np.fft.ifft(x, axis=-1)


def cosine_sum(coeffs: np.ndarray, k: np.ndarray, s0: float, ds: float, n: int,
               out: np.ndarray | None = None) -> np.ndarray:
    """``Re sum_p coeffs[r, p] exp(i k_p (s0 + m ds))`` for m = 0 .. n-1.

    The grid is cut into blocks of ``BLOCK_FFT_LENGTH - P + 1`` points, each
    one chirp-z transform of the coefficients shifted to the block's start; all
    blocks of all rows go through one batched FFT.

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
    out : ndarray, shape (rows, n), float, optional
        Where to write the sums (e.g. a slice of a record), instead of a new array.

    Returns
    -------
    ndarray, shape (rows, n)
        ``out`` if given.
    """
    coeffs = np.atleast_2d(coeffs)
    rows = coeffs.shape[0]
    if out is None:
        out = np.empty((rows, max(int(n), 0)))
    if n <= 0:
        return out
    k = np.asarray(k, dtype=float)
    step = float((k[1] - k[0]) * ds) if k.size > 1 else 0.0
    block = max(1, min(int(n), fft_length(BLOCK_FFT_LENGTH) - k.size + 1))
    length, pre, kernel_fft, post = _plan(k.size, block, step, float(k[0] * ds))
    n_blocks = -(-int(n) // block)
    # Each block's start goes into its coefficients, so one cached plan serves
    # every block, every start (both wheelsets, any junction time) on this grid.
    starts = s0 + ds * block * np.arange(n_blocks)
    a = (coeffs[:, None, :] * pre) * np.exp(1j * np.outer(starts, k))[None]
    spectrum = np.fft.fft(a, n=length, axis=-1)
    spectrum *= kernel_fft
    conv = _ifft_in_place(spectrum)[..., :block]
    conv *= post
    full = (n_blocks - 1) * block
    blocks = out[:, :full]
    blocks.shape = (rows, n_blocks - 1, block)  # a view of ``out``, or an error, never a copy
    blocks[...] = conv.real[:, :-1]
    out[:, full:] = conv.real[:, -1, :n - full]
    return out


def cosine_sum_direct(coeffs: np.ndarray, k: np.ndarray, s0: float, ds: float, n: int
                      ) -> np.ndarray:
    """The same sum by direct summation, ``P x n`` exponentials (reference for tests).

    Parameters
    ----------
    coeffs, k, s0, ds, n
        As in :func:`cosine_sum`.

    Returns
    -------
    ndarray, shape (rows, n)
    """
    coeffs = np.atleast_2d(coeffs)
    s = s0 + ds * np.arange(int(n))
    return (coeffs @ np.exp(1j * np.outer(np.asarray(k, dtype=float), s))).real

