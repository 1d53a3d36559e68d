"""Track irregularity as the output of a linear filter driven by white noise.

The ORE B176 vertical-level spectrum (paper eq. 39) is rational in the
wavenumber ``W`` [rad/m]:

    Phi(W) = A Oc^2 / ((W^2 + Or^2)(W^2 + Oc^2)) = 2 Q |G(iW)|^2,
    G(s) = Oc / ((s + Or)(s + Oc)),   Q = A / 2,

so the level is a second-order filter ``G`` of a spatial white noise of
intensity ``Q`` [m^2 rad / m ... per metre of track] (``E[w(x) w(x')] = Q delta(x - x')``).
The factor 2 is the paper's normalisation: the variance over a band is
``(1 / 2 pi) int Phi dW`` over positive ``W`` only, while a filter driven by white
noise of intensity ``Q`` has variance ``(1 / 2 pi) int |G|^2 Q dW`` over both signs.
The cross-level spectrum has one more factor ``W^2 / (W^2 + Os^2)``, hence
``G_c(s) = Oc s / ((s + Or)(s + Oc)(s + Os))``, a third-order filter.

Band limit.  The paper's synthesis holds no wavelength below 3 m, while the
ORE B176 spectrum runs on to every wavenumber; ``wavelength_min`` multiplies
both spectra by a low-pass in the wavenumber, n more states per filter, so that
a detector does not expect frame vibration the track does not excite.  Either a
Butterworth (``|B(iW)|^2 = 1 / (1 + (W / Wc)^(2 n))``, ``Wc = 2 pi /
wavelength_min``) or, for a cut as sharp as the synthesis's with the same
states, an elliptic (Cauer) low-pass of the same order: ripple ``ELLIPTIC_RIPPLE``
in the pass band, ``ELLIPTIC_STOPBAND`` down in the stop band, its pass band ending
at ``ELLIPTIC_EDGE`` Wc.  Against a brick wall at 3 m, a Butterworth of order 8
puts 20 % of the 3-4 m band's power in the wrong place, the elliptic of order 8
2.4 % (``tests/test_detectors_point_settings.py``; the edge is where that
integral is least for this ripple and stop band).

Spatial to temporal, in one place (:func:`track_input_model`): at speed V,
``x = V t``, so ``d/dt = V d/dx`` (the spatial A and B are multiplied by V) and
the spatial white noise becomes a temporal one of intensity ``Q / V``.

The trailing wheelset sees the same rails ``2 a_b / V`` later.  The delay
``exp(-s tau)`` is replaced by its [n/n] Pade approximant: an all-pass filter
(exact amplitude), whose phase error at the shortest synthesised wavelength
(``W 2 a_b = 2 pi 2.5 / 3 = 5.2 rad``) is 4e-3 rad for n = 5 and 2e-4 rad for
n = 6 (the default).  The delay is speed-independent in space (2.5 m), so one
order suits every speed; a chain of sample delays would need
``2 a_b fs / V`` states per rail signal (75 at 60 km/h and 500 Hz) against 6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.integrate
import scipy.signal

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.track import (
    CROSS_LEVEL_OMEGA_S,
    OMEGA_C,
    OMEGA_R,
    SIGMA_BAND,
    cross_level_psd,
    quality_constant,
)

__all__ = [
    "ELLIPTIC_EDGE",
    "ELLIPTIC_RIPPLE",
    "ELLIPTIC_STOPBAND",
    "LOWPASS_KINDS",
    "ShapingFilter",
    "TrackInputModel",
    "cross_level_constant",
    "cross_level_filter",
    "pade_delay",
    "track_input_model",
    "vertical_filter",
]


#: Shapes of the band limit: ``lowpass_kind`` of the filters below.
LOWPASS_KINDS: tuple[str, ...] = ("butterworth", "elliptic")
#: The elliptic low-pass: pass-band ripple [dB], stop-band attenuation [dB] and the pass
#: band's edge as a fraction of ``2 pi / wavelength_min``.
ELLIPTIC_RIPPLE = 0.05
ELLIPTIC_STOPBAND = 40.0
ELLIPTIC_EDGE = 0.98


@dataclass(frozen=True)
class ShapingFilter:
    """Spatial shaping filter ``dxi/dx = A xi + B w``, ``eta = C xi``.

    Attributes
    ----------
    A : ndarray, shape (n, n)
        [rad/m].
    B : ndarray, shape (n, 1)
    C : ndarray, shape (1, n)
    intensity : float
        ``Q`` of the spatial white noise ``w`` [m^2 / m].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    intensity: float

    def psd(self, wavenumber: np.ndarray) -> np.ndarray:
        """Output PSD in the paper's normalisation, ``2 Q |G(iW)|^2`` [m^2 / (rad/m)]."""
        w = np.atleast_1d(np.asarray(wavenumber, dtype=float))
        n = self.A.shape[0]
        G = np.array([(self.C @ np.linalg.solve(1j * wi * np.eye(n) - self.A, self.B))[0, 0]
                      for wi in w])
        return 2.0 * self.intensity * np.abs(G) ** 2

    @property
    def variance(self) -> float:
        """Total variance of the output [m^2] (all wavenumbers), from a Lyapunov equation."""
        P = _lyapunov(self.A, self.intensity * self.B @ self.B.T)
        return float((self.C @ P @ self.C.T)[0, 0])


def _lyapunov(A: np.ndarray, W: np.ndarray) -> np.ndarray:
    import scipy.linalg

    P = scipy.linalg.solve_continuous_lyapunov(A, -W)
    return 0.5 * (P + P.T)


def _read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    for a in arrays:
        a.setflags(write=False)
    return arrays


@lru_cache(maxsize=64)
def _from_poles(poles: tuple[float, ...], gain: float, zero_at_origin: bool,
                wavelength_min: float | None = None, lowpass_order: int = 4,
                lowpass_kind: str = "butterworth") -> tuple:
    # Cached (read-only arrays): the Kalman bank builds dozens of models per record,
    # all with the same spectra shapes; only the intensities change.
    num = np.array([gain, 0.0] if zero_at_origin else [gain])
    den = np.poly(-np.asarray(poles))
    if wavelength_min is not None:
        wc = 2 * math.pi / wavelength_min
        if lowpass_kind == "elliptic":
            b, a = scipy.signal.ellip(lowpass_order, ELLIPTIC_RIPPLE, ELLIPTIC_STOPBAND,
                                      ELLIPTIC_EDGE * wc, analog=True)
        else:  # Butterworth, -3 dB at 2 pi / wavelength_min
            b, a = scipy.signal.butter(lowpass_order, wc, analog=True)
        num, den = np.polymul(num, b), np.polymul(den, a)
    A, B, C, _ = scipy.signal.tf2ss(num, den)
    return _read_only(A, B, C)


def _check_band(wavelength_min: float | None, lowpass_order: int,
                lowpass_kind: str = "butterworth") -> None:
    if lowpass_kind not in LOWPASS_KINDS:
        raise ParameterError(f"unknown lowpass_kind {lowpass_kind!r}; choose one of "
                             f"{list(LOWPASS_KINDS)}")
    if wavelength_min is None:
        return
    if not (isinstance(wavelength_min, (int, float, np.floating)) and math.isfinite(wavelength_min)
            and wavelength_min > 0):
        raise ParameterError(f"wavelength_min must be > 0 m or None, got {wavelength_min!r}")
    if not (isinstance(lowpass_order, (int, np.integer)) and 1 <= lowpass_order <= 8):
        raise ParameterError(f"lowpass_order must be an integer in [1, 8], got {lowpass_order!r}")


def vertical_filter(sigma: float, wavelength_min: float | None = None,
                    lowpass_order: int = 4, lowpass_kind: str = "butterworth") -> ShapingFilter:
    """Shaping filter of the ORE B176 vertical level (eq. 39) for a UIC 518 sigma.

    Parameters
    ----------
    sigma : float
        Standard deviation of the level over 3-25 m [m] (of the unfiltered spectrum).
    wavelength_min : float, optional
        If given, the spectrum is also low-passed in the wavenumber (Butterworth
        of ``lowpass_order``, -3 dB at ``2 pi / wavelength_min``) [m]: a track
        whose irregularity holds no wavelengths much shorter than that (the
        synthesis of :mod:`damperwatch.simulators.track` stops at 3 m).
    lowpass_order : int
        Order of that low-pass.
    lowpass_kind : {"butterworth", "elliptic"}
        Its shape (module docstring).
    """
    _check_band(wavelength_min, lowpass_order, lowpass_kind)
    A, B, C = _from_poles((OMEGA_R, OMEGA_C), OMEGA_C, False, wavelength_min, lowpass_order,
                          lowpass_kind)
    return ShapingFilter(A, B, C, 0.5 * quality_constant(sigma))


def cross_level_constant(sigma: float) -> float:
    """Scale of :func:`~damperwatch.simulators.track.cross_level_psd` for a 3-25 m sigma [m]."""
    return 2 * math.pi * sigma**2 / _cross_level_band_integral()


@lru_cache(maxsize=1)
def _cross_level_band_integral() -> float:
    """Integral of the unit cross-level PSD over the 3-25 m band (a constant, cached)."""
    lo, hi = 2 * math.pi / SIGMA_BAND[1], 2 * math.pi / SIGMA_BAND[0]
    return scipy.integrate.quad(lambda w: float(cross_level_psd(w, 1.0)), lo, hi)[0]


def cross_level_filter(sigma: float, wavelength_min: float | None = None,
                       lowpass_order: int = 4, lowpass_kind: str = "butterworth") -> ShapingFilter:
    """Shaping filter of the ERRI B176 cross-level (rail 2 minus rail 1) for a 3-25 m sigma [m].

    ``wavelength_min``, ``lowpass_order`` and ``lowpass_kind`` as in :func:`vertical_filter`.
    """
    _check_band(wavelength_min, lowpass_order, lowpass_kind)
    A, B, C = _from_poles((OMEGA_R, OMEGA_C, CROSS_LEVEL_OMEGA_S), OMEGA_C, True,
                          wavelength_min, lowpass_order, lowpass_kind)
    return ShapingFilter(A, B, C, 0.5 * cross_level_constant(sigma) if sigma > 0 else 0.0)


def pade_delay(order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """[n/n] Pade approximant of ``exp(-p)`` in the normalised variable ``p = s tau``.

    ``exp(-p) ~ sum_k (-1)^k c_k p^k / sum_k c_k p^k``,
    ``c_k = (2n - k)! n! / ((2n)! k! (n - k)!)``.  For a delay tau the state
    space is ``(A / tau, B / tau, C, D)``.

    Returns
    -------
    A, B, C, D : ndarray
        Shapes (n, n), (n, 1), (1, n), (1, 1).
    """
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= 12):
        raise ParameterError(f"pade_order must be an integer in [1, 12], got {order!r}")
    return tuple(x.copy() for x in _pade(int(order)))


@lru_cache(maxsize=16)
def _pade(n: int) -> tuple[np.ndarray, ...]:
    f = math.factorial
    c = np.array([f(2 * n - k) * f(n) / (f(2 * n) * f(k) * f(n - k)) for k in range(n + 1)])
    num = (c * (-1.0) ** np.arange(n + 1))[::-1]
    den = c[::-1]
    return _read_only(*scipy.signal.tf2ss(num, den))


@dataclass(frozen=True)
class TrackInputModel:
    """Temporal model of the irregularity under the four wheels at one speed.

    ``dxi/dt = A xi + G w`` with white ``w`` (vertical, cross-level) of
    intensity ``diag(Qc)`` [m^2 / s ...], and the wheel inputs ``u = E xi``
    (wheels 11, 12, 21, 22) [m].

    Attributes
    ----------
    A : ndarray, shape (n, n)
        [1/s].
    G : ndarray, shape (n, 2)
    Qc : ndarray, shape (2, 2)
    E : ndarray, shape (4, n)
    """

    A: np.ndarray
    G: np.ndarray
    Qc: np.ndarray
    E: np.ndarray


def track_input_model(speed: float, sigma: float, cross_level_sigma: float, wheelbase: float,
                      pade_order: int = 6, wavelength_min: float | None = None,
                      lowpass_order: int = 4, lowpass_kind: str = "butterworth"
                      ) -> TrackInputModel:
    """The irregularity under each wheel as a state-space model at speed V.

    States: vertical-level filter (2), cross-level filter (3) (each plus
    ``lowpass_order`` with ``wavelength_min``), Pade delay of the level (n) and
    of the cross-level (n).  Rail 1 carries ``v - c/2``,
    rail 2 ``v + c/2`` (the convention of :mod:`damperwatch.simulators.track`).

    Parameters
    ----------
    speed : float
        V [m/s].
    sigma : float
        Vertical level sigma over 3-25 m [m].
    cross_level_sigma : float
        Cross-level sigma over 3-25 m [m]; 0 removes its noise input.
    wheelbase : float
        ``2 a_b`` [m].
    pade_order : int
        Order of the delay approximant.
    wavelength_min : float, optional
        Shortest wavelength of the irregularity [m]: both spectra low-passed
        there (see :func:`vertical_filter`); None keeps the plain ORE B176 shape.
    lowpass_order : int
        Order of that low-pass.
    lowpass_kind : {"butterworth", "elliptic"}
        Its shape (module docstring).

    Returns
    -------
    TrackInputModel
    """
    if not speed > 0:
        raise ParameterError(f"speed must be > 0 m/s, got {speed!r}")
    v = vertical_filter(sigma, wavelength_min, lowpass_order, lowpass_kind)
    c = cross_level_filter(cross_level_sigma, wavelength_min, lowpass_order, lowpass_kind)
    pade_delay(pade_order)  # validates the order
    Ad, Bd, Cd, Dd = _pade(int(pade_order))
    tau = wheelbase / speed
    Ad, Bd = Ad / tau, Bd / tau
    nv, nc, nd = v.A.shape[0], c.A.shape[0], Ad.shape[0]
    n = nv + nc + 2 * nd
    sv, sc = slice(0, nv), slice(nv, nv + nc)
    sdv, sdc = slice(nv + nc, nv + nc + nd), slice(nv + nc + nd, n)
    A = np.zeros((n, n))
    A[sv, sv] = speed * v.A  # d/dt = V d/dx
    A[sc, sc] = speed * c.A
    A[sdv, sdv] = Ad
    A[sdv, sv] = Bd @ v.C
    A[sdc, sdc] = Ad
    A[sdc, sc] = Bd @ c.C
    G = np.zeros((n, 2))
    G[sv, 0:1] = speed * v.B
    G[sc, 1:2] = speed * c.B
    Qc = np.diag([v.intensity / speed, c.intensity / speed])  # spatial -> temporal noise
    # Level and cross-level at the leading and the trailing wheelset, then per wheel.
    lead_v = np.zeros(n)
    lead_v[sv] = v.C[0]
    lead_c = np.zeros(n)
    lead_c[sc] = c.C[0]
    trail_v = np.zeros(n)
    trail_v[sdv] = Cd[0]
    trail_v += Dd[0, 0] * lead_v
    trail_c = np.zeros(n)
    trail_c[sdc] = Cd[0]
    trail_c += Dd[0, 0] * lead_c
    E = np.vstack([lead_v - 0.5 * lead_c, lead_v + 0.5 * lead_c,
                   trail_v - 0.5 * trail_c, trail_v + 0.5 * trail_c])
    return TrackInputModel(A=A, G=G, Qc=Qc, E=E)
