"""Track irregularity spectra as objects: the PSD, its rational factor, its constant.

One :class:`TrackSpectrum` holds what the synthesis (:mod:`~damperwatch.simulators.track`)
and the detectors' shaping filters (:mod:`damperwatch.detectors.shaping`) both
need, so the ORE B176 constants live in one place:

* ``psd(W, A)``: the one-sided spatial PSD [m^2 / (rad/m)] at wavenumbers W [rad/m];
* ``rational_factor()``: polynomials ``(num, den)`` in the spatial Laplace
  variable ``s`` [rad/m] with ``|num(iW) / den(iW)|^2 = psd(W, 1)``, stable and
  minimum phase (the shaping filter driven by white noise of intensity ``A / 2``
  in the paper's normalisation);
* ``constant(sigma)``: the ``A`` [m rad] for which the 3-25 m components have
  standard deviation ``sigma`` [m] (eq. 40-41: ``sigma^2 = (1 / 2 pi) int PSD``).

Everything is spatial; the speed converts to time elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CROSS_LEVEL", "CROSS_LEVEL_OMEGA_S", "OMEGA_C", "OMEGA_R", "SIGMA_BAND",
           "VERTICAL", "TrackSpectrum"]

#: ORE B176 spectrum constants [rad/m] (paper, after eq. 39).
OMEGA_C = 0.8246
OMEGA_R = 0.0206
#: Third break wavenumber of the ORE/ERRI B176 cross-level spectrum [rad/m].
CROSS_LEVEL_OMEGA_S = 0.4380
#: Band of wavelengths over which UIC 518 defines sigma [m].
SIGMA_BAND = (3.0, 25.0)


@dataclass(frozen=True)
class TrackSpectrum:
    """ORE B176-type spectrum ``A Oc^2 / ((W^2+Or^2)(W^2+Oc^2))``, optionally high-passed.

    With ``omega_s`` the spectrum is multiplied by ``W^2 / (W^2 + Os^2)`` (the
    ERRI B176 cross-level shape).

    Parameters
    ----------
    name : str
        What it describes, e.g. ``"vertical"``.
    omega_r, omega_c : float
        Break wavenumbers [rad/m].
    omega_s : float, optional
        High-pass break wavenumber [rad/m]; None for none.
    """

    name: str
    omega_r: float = OMEGA_R
    omega_c: float = OMEGA_C
    omega_s: float | None = None

    # -------------------------------------------------------------- the PSD
    def psd(self, wavenumber: np.ndarray | float, A: float) -> np.ndarray:
        """One-sided PSD [m^2 / (rad/m)] at ``wavenumber`` [rad/m] for constant ``A`` [m rad].

        Parameters
        ----------
        wavenumber : array_like
            Spatial angular frequency Omega [rad/m].
        A : float
            Constant [m rad] (see :meth:`constant`).
        """
        w2 = np.asarray(wavenumber, dtype=float) ** 2
        base = A * self.omega_c**2 / ((w2 + self.omega_r**2) * (w2 + self.omega_c**2))
        if self.omega_s is None:
            return base
        return base * w2 / (w2 + self.omega_s**2)

    # ------------------------------------------------------ rational factor
    @property
    def poles(self) -> tuple[float, ...]:
        """Break wavenumbers [rad/m]: the factor's poles are at ``s = -pole``."""
        return (self.omega_r, self.omega_c) + (() if self.omega_s is None else (self.omega_s,))

    @property
    def gain(self) -> float:
        """Numerator constant of the factor [rad/m]: ``Oc``."""
        return self.omega_c

    @property
    def zero_at_origin(self) -> bool:
        """True if the factor has a zero at ``s = 0`` (the high-passed shape)."""
        return self.omega_s is not None

    def rational_factor(self) -> tuple[np.ndarray, np.ndarray]:
        """``(num, den)``: ``H(s) = Oc [s] / prod (s + pole)``, ``|H(iW)|^2 = psd(W, 1)``.

        Coefficients in decreasing powers of ``s`` (as :func:`scipy.signal.tf2ss`
        takes them).
        """
        num = np.array([self.gain, 0.0] if self.zero_at_origin else [self.gain])
        return num, np.poly(-np.asarray(self.poles))

    # ------------------------------------------------------------- constant
    def band_integral(self, wavelengths: tuple[float, float] = SIGMA_BAND) -> float:
        """``int psd(W, 1) dW`` over the wavenumbers of the band [rad/m].

        Closed form for the plain shape (partial fractions,
        ``Oc^2 [atan(W/Or)/Or - atan(W/Oc)/Oc] / (Oc^2 - Or^2)``), quadrature
        for the high-passed one.

        Parameters
        ----------
        wavelengths : (float, float)
            Shortest and longest wavelength of the band [m].
        """
        lo, hi = 2 * math.pi / max(wavelengths), 2 * math.pi / min(wavelengths)
        if self.omega_s is None:
            r, c = self.omega_r, self.omega_c

            def primitive(w: float) -> float:
                return (math.atan(w / r) / r - math.atan(w / c) / c) / (c**2 - r**2)

            return self.omega_c**2 * (primitive(hi) - primitive(lo))
        import scipy.integrate  # here only: its import costs as much as 100 dataset records

        return scipy.integrate.quad(lambda w: float(self.psd(w, 1.0)), lo, hi)[0]

    def constant(self, sigma: float, wavelengths: tuple[float, float] = SIGMA_BAND) -> float:
        """``A`` [m rad] that gives standard deviation ``sigma`` [m] over the band.

        ``A = 2 pi sigma^2 / int_band psd(W, 1) dW`` (eq. 40-41).

        Parameters
        ----------
        sigma : float
            Standard deviation over the band [m].
        wavelengths : (float, float)
            Band [m].
        """
        return 2 * math.pi * sigma**2 / self.band_integral(wavelengths)

    def white_noise_intensity(self, sigma: float) -> float:
        """Intensity [m^2 rad / m ...] of the white noise driving :meth:`rational_factor`.

        ``A / 2`` for the paper's one-sided normalisation (the shaping filters'
        convention); 0 for ``sigma = 0``.

        Parameters
        ----------
        sigma : float
            Standard deviation over the 3-25 m band [m].
        """
        return 0.5 * self.constant(sigma) if sigma > 0 else 0.0


#: The ORE B176 vertical level (eq. 39).
VERTICAL = TrackSpectrum("vertical")
#: The ERRI B176 cross-level (rail 2 minus rail 1).
CROSS_LEVEL = TrackSpectrum("cross-level", omega_s=CROSS_LEVEL_OMEGA_S)
