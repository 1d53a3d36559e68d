"""Sums of equally spaced sinusoids on a uniform grid, by chirp-z transform.

Both the track profile (wavenumbers ``Omega_p`` over positions) and the
steady-state response (frequencies ``omega_p = V Omega_p`` over time) are sums
``Re sum_p c_p exp(i k_p s_m)`` with ``k_p = k_0 + p dk`` and ``s_m = s_0 + m ds``.
Directly that costs ``P x n`` complex exponentials.  Bluestein's identity
``p m = (p^2 + m^2 - (m - p)^2) / 2`` turns the sum into the convolution of the
``P`` coefficients (times the chirp ``w^(p^2/2)``, ``w = exp(i dk ds)``) with the
long chirp ``w^(-j^2/2)``, followed by ``w^(m^2/2)``.

The long chirp depends on the grid only, so it is cut into overlapping
segments whose FFTs are cached (overlap-save, FFT length ``BLOCK_FFT_LENGTH``,
small enough to stay in cache): a record pays one forward FFT of its
coefficients per row and one inverse FFT per block of ``L - P + 1`` samples.
A record of a speed seen before reuses the plan.

Accuracy.  The chirp phases ``delta j^2 / 2`` are reduced modulo ``2 pi`` in
extended precision (``numpy.longdouble``) before the exponential, so they stay
exact to about 1e-13 rad up to the longest records; the FFT round-off adds
about ``eps log2 L`` of the rows' RMS.  :func:`cosine_sum_direct` is the plain
summation the tests compare with (agreement ~1e-12 of the RMS).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["BLOCK_FFT_LENGTH", "GROUP_BLOCKS", "cosine_sum", "cosine_sum_direct", "fft_length"]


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
#: ``P - 1`` samples each block overlaps the next are a few per cent.
BLOCK_FFT_LENGTH = 4096
#: Blocks transformed together when a record has more than twice as many
#: (``GROUP_BLOCKS`` x 64 kB per row stays in cache; fewer blocks go at once).
GROUP_BLOCKS = 4

#: 2 pi in extended precision, for the reduction of the chirp phases.
_TWO_PI = np.longdouble("6.283185307179586476925286766559005768")


def _unit_phasors(step: float, carrier_step: float, j: np.ndarray) -> np.ndarray:
    """``exp(i (step j^2 / 2 + carrier_step j))`` with the phase reduced mod 2 pi first."""
    jl = j.astype(np.longdouble)
    phase = (np.longdouble(step) * (jl * jl) / 2 + np.longdouble(carrier_step) * jl) % _TWO_PI
    return np.exp(1j * phase.astype(float))


@lru_cache(maxsize=16)
def _plan(n_terms: int, n: int, step: float, carrier_step: float
          ) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray]:
    """Grid-only parts of the transform (cached, read-only arrays).

    Returns ``(L, block, pre, segments_fft, post)``: ``pre[p] = w^(p^2/2)`` (P,);
    the FFTs of the overlapping segments of ``w^(-j^2/2)``, j from ``b block - (P-1)``
    to ``b block + block - 1`` (n_blocks, L); ``post[m] = w^(m^2/2) exp(i carrier_step m)``
    (n_blocks block,); ``w = exp(i step)``.
    """
    length = fft_length(BLOCK_FFT_LENGTH) if n + n_terms - 1 > BLOCK_FFT_LENGTH \
        else fft_length(n + n_terms - 1)
    block = length - n_terms + 1
    n_blocks = -(-n // block)
    j = np.arange(-(n_terms - 1), n_blocks * block, dtype=np.int64)
    kernel = np.conj(_unit_phasors(step, 0.0, j))
    windows = np.lib.stride_tricks.sliding_window_view(kernel, length)[::block]
    segments_fft = np.fft.fft(windows[:n_blocks], axis=-1)
    pre = _unit_phasors(step, 0.0, np.arange(n_terms, dtype=np.int64))
    post = _unit_phasors(step, carrier_step, np.arange(n_blocks * block, dtype=np.int64))
    for array in (pre, segments_fft, post):
        array.flags.writeable = False
    return length, block, pre, segments_fft, post


def _ifft_in_place(x: np.ndarray) -> np.ndarray:
    """Inverse FFT along the last axis, into ``x`` where numpy can (>= 2.0)."""
    try:
        return np.fft.ifft(x, axis=-1, out=x)
    except TypeError:  # numpy < 2.0: no ``out``
        return np.fft.ifft(x, axis=-1)


def cosine_sum(coeffs: np.ndarray, k: np.ndarray, s0: float, ds: float, n: int,
               out: np.ndarray | None = None) -> np.ndarray:
    """``Re sum_p coeffs[r, p] exp(i k_p (s0 + m ds))`` for m = 0 .. n-1.

    Parameters
    ----------
    coeffs : ndarray, shape (rows, P), complex
        Complex amplitudes, one row per signal.
    k : ndarray, shape (P,)
        Equally spaced angular frequencies (rad/m or rad/s, matching ``s``).
    s0 : float or ndarray, shape (rows,)
        Grid start (m or s), one for all rows or one per row (e.g. the positions
        of both wheelsets on one grid spacing: one transform for both).
    ds : float
        Grid spacing (m or s).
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
    length, block, pre, segments_fft, post = _plan(k.size, int(n), step, float(k[0] * ds))
    n_blocks = segments_fft.shape[0]
    # The grid start goes into the coefficients: one cached plan serves every start
    # on the grid (both wheelsets, any junction time).
    # C order: a transposed ``coeffs`` (the closed form passes ``Y.T``) would otherwise
    # make the FFTs below run along a strided axis, about 1.4 times slower.
    s0 = s0 if np.ndim(s0) == 0 else np.asarray(s0, dtype=float)[:, None]
    a = np.multiply(coeffs, np.exp(1j * k * s0) * pre, order="C")
    spectrum = np.fft.fft(a, n=length, axis=-1)  # (rows, L): once per row
    # A few blocks at a time (GROUP_BLOCKS), so that the products, their inverse
    # FFTs and the chirp stay in cache (the whole (rows, n_blocks, L) array of a 2 km
    # record at 60 km/h is 3 MB); the same operations on every element, the same bits.
    group = n_blocks if n_blocks <= 2 * GROUP_BLOCKS else GROUP_BLOCKS
    work = np.empty((rows, group, length), dtype=complex)
    post = post.reshape(n_blocks, block)
    for b0 in range(0, n_blocks, group):
        b1 = min(b0 + group, n_blocks)
        # One contiguous product per row and block: numpy runs a broadcast product
        # (``spectrum[:, None, :] * segments_fft``) through its buffered iterator at
        # three times the instructions, for the same bits.
        for r in range(rows):
            for b in range(b0, b1):
                np.multiply(spectrum[r], segments_fft[b], out=work[r, b - b0])
        conv = _ifft_in_place(work[:, :b1 - b0])[..., k.size - 1:]  # overlap-save: valid part
        conv *= post[b0:b1]
        start, stop = b0 * block, min(b1 * block, n)
        whole = (stop - start) // block  # blocks that fit in ``out`` entirely
        if whole:
            dest = out[:, start:start + whole * block]
            dest.shape = (rows, whole, block)  # a view of ``out``, or an error, never a copy
            dest[...] = conv.real[:, :whole]
        if start + whole * block < stop:  # the record's last, partial block
            out[:, start + whole * block:stop] = conv.real[:, whole, :stop - start - whole * block]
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

