"""Vertical track irregularities: ORE B176 spectrum, UIC 518 quality, synthesis.

Everything here is *spatial*: wavenumbers ``Omega`` in rad/m, wavelengths in m,
positions in m.  The conversion to time (``omega = V Omega``) happens in one
place, :meth:`TrackProfile.wheel_inputs`.

The profile of rail k is ``eta_k(x) = f(x) Re sum_p a_kp exp(i Omega_p x)`` over
the discrete spectrum of eq. (42) with the smoothing ``f`` of eq. (44).  Rail
1 (side k = 1) carries ``v - c/2`` and rail 2 ``v + c/2``, where ``v`` is the
vertical level and ``c = eta_2 - eta_1`` the cross-level (zero in the paper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.sinusoids import cosine_sum
from damperwatch.simulators.spectrum import (
    CROSS_LEVEL,
    CROSS_LEVEL_OMEGA_S,
    OMEGA_C,
    OMEGA_R,
    SIGMA_BAND,
    VERTICAL,
)

__all__ = [
    "CROSS_LEVEL_OMEGA_S",
    "OMEGA_C",
    "OMEGA_R",
    "QUALITY_SIGMA",
    "SYNTHESES",
    "UIC518_SIGMA",
    "TrackProfile",
    "TrackSettings",
    "band_integral",
    "cross_level_psd",
    "quality_constant",
    "smoothing",
    "synthesise",
    "vertical_psd",
]

#: UIC 518 standard deviation of the vertical level over 3-25 m [m], by speed
#: band (km/h, upper bound inclusive) and quality index.  The 120-160 km/h row
#: is the one the paper quotes (1.4 mm QN1, 1.7 mm QN2).
UIC518_SIGMA: dict[tuple[float, float], dict[str, float]] = {
    (0.0, 80.0): {"QN1": 2.3e-3, "QN2": 2.6e-3},
    (80.0, 120.0): {"QN1": 1.8e-3, "QN2": 2.1e-3},
    (120.0, 160.0): {"QN1": 1.4e-3, "QN2": 1.7e-3},
    (160.0, 200.0): {"QN1": 1.2e-3, "QN2": 1.5e-3},
    (200.0, 300.0): {"QN1": 1.0e-3, "QN2": 1.3e-3},
}
#: The paper's values (120-160 km/h), used by ``quality="QN1"`` / ``"QN2"``.
QUALITY_SIGMA = dict(UIC518_SIGMA[(120.0, 160.0)])

#: Available syntheses: fixed amplitudes and random phases (the paper's eq. 42-43),
#: or random Gaussian amplitudes and phases (a Gaussian process with the same PSD).
SYNTHESES = ("paper", "gaussian")



def vertical_psd(wavenumber: np.ndarray | float, A: float) -> np.ndarray:
    """ORE B176 vertical-level PSD, eq. (39): ``A Oc^2 / ((W^2 + Or^2)(W^2 + Oc^2))``.

    :data:`~damperwatch.simulators.spectrum.VERTICAL`'s ``psd``.

    Parameters
    ----------
    wavenumber : array_like
        Spatial angular frequency Omega [rad/m].
    A : float
        Quality constant [m rad] (see :func:`quality_constant`).

    Returns
    -------
    ndarray
        PSD [m^2 / (rad/m)], one-sided in the paper's normalisation: the variance
        over a band is ``(1 / 2 pi) * integral of PSD dOmega`` (eq. 40-41).
    """
    return VERTICAL.psd(wavenumber, A)


def cross_level_psd(wavenumber: np.ndarray | float, A: float) -> np.ndarray:
    """ORE/ERRI B176 cross-level shape ``A Oc^2 W^2 / ((W^2+Or^2)(W^2+Oc^2)(W^2+Os^2))``.

    Same normalisation as :func:`vertical_psd`; ``A`` here scales the
    cross-level (rail height difference) spectrum [m^2 / (rad/m)].
    :data:`~damperwatch.simulators.spectrum.CROSS_LEVEL`'s ``psd``.

    Parameters
    ----------
    wavenumber : array_like
        Omega [rad/m].
    A : float
        Level constant [m rad].
    """
    return CROSS_LEVEL.psd(wavenumber, A)


def band_integral(wavelengths: tuple[float, float] = SIGMA_BAND) -> float:
    """``I_0`` of eq. (41): integral of ``1 / ((W^2+Or^2)(W^2+Oc^2))`` over the band.

    Closed form by partial fractions,
    ``[atan(W/Or)/Or - atan(W/Oc)/Oc] / (Oc^2 - Or^2)`` between the limits.

    Parameters
    ----------
    wavelengths : (float, float)
        Shortest and longest wavelength of the band [m].
    """
    return VERTICAL.band_integral(wavelengths) / OMEGA_C**2


def quality_constant(sigma: float, wavelengths: tuple[float, float] = SIGMA_BAND) -> float:
    """Quality constant ``A`` of eq. (40) for a band standard deviation ``sigma``.

    ``A = 2 pi sigma^2 / (Oc^2 I_0)``, so that the 3-25 m components of the
    vertical level have standard deviation ``sigma``
    (:meth:`~damperwatch.simulators.spectrum.TrackSpectrum.constant` of ``VERTICAL``).

    Parameters
    ----------
    sigma : float
        Standard deviation of the vertical level over the band [m].
    wavelengths : (float, float)
        Band [m].

    Returns
    -------
    float
        ``A`` [m rad].
    """
    return VERTICAL.constant(sigma, wavelengths)


def smoothing(x: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothing function ``f`` of eq. (44) and its derivative ``df/dx`` [1/m].

    ``f = 6 s^5 - 15 s^4 + 10 s^3`` with ``s = x / L0`` for ``0 < x < L0``, 0 before,
    1 after; ``f`` is C2-continuous, so the lead-in does not kick the model.

    Parameters
    ----------
    x : ndarray
        Position of the wheelset along the track [m].
    length : float
        Smoothing length ``L0`` [m]; 0 switches the smoothing off.
    """
    x = np.asarray(x, dtype=float)
    if length <= 0:
        return (x > 0).astype(float), np.zeros_like(x)
    s = np.clip(x / length, 0.0, 1.0)
    f = s**3 * (10 - 15 * s + 6 * s**2)
    df = 30 * s**2 * (1 - s) ** 2 / length
    return f, df


def _positive(name: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(f"track parameter {name} must be > 0 {unit}, got {value!r}")


@dataclass(frozen=True)
class TrackSettings:
    """How to synthesise a track.

    Parameters
    ----------
    length : float
        Track length [m] run over by the leading wheelset (paper: 2000 m).
    sigma : float
        Standard deviation of the vertical level over 3-25 m [m]
        (QN1 = 1.4e-3, QN2 = 1.7e-3 at 120-160 km/h).
    synthesis : {"paper", "gaussian"}
        Fixed amplitudes, random phases (eq. 42-43), or Gaussian amplitudes.
    n_components : int or None
        Number of spectral components ``N + 1`` (paper: 300).  Their spacing
        ``dOmega`` makes the synthesised track periodic, repeating every
        ``2 pi / dOmega`` (:attr:`period`: 920 m for 300 components over
        3-120 m), so a longer record runs over the same track again and its
        statistics stop averaging down with length, unlike a real line's.  None:
        as many as ``length`` needs for the track not to repeat within it
        (spacing ``2 pi / length``; :attr:`component_count`).
    wavelength_min, wavelength_max : float
        Wavelength range of the synthesis [m] (paper: 3 m and 120 m).
    smoothing_length : float
        ``L0`` of eq. (44) [m]; not given by the paper, 100 m (almost one longest
        wavelength) by default.  The lead-in is excluded from RMS statistics.
    cross_level_sigma : float
        Standard deviation of the cross-level ``eta_2 - eta_1`` over 3-25 m [m];
        0 (both rails alike) in the paper.
    """

    length: float = 2000.0
    sigma: float = QUALITY_SIGMA["QN1"]
    synthesis: str = "paper"
    n_components: int | None = 300
    wavelength_min: float = 3.0
    wavelength_max: float = 120.0
    smoothing_length: float = 100.0
    cross_level_sigma: float = 0.0

    def __post_init__(self) -> None:
        _positive("length", self.length, "m")
        _positive("sigma", self.sigma, "m")
        _positive("wavelength_min", self.wavelength_min, "m")
        _positive("wavelength_max", self.wavelength_max, "m")
        if self.synthesis not in SYNTHESES:
            raise ParameterError(
                f"unknown synthesis {self.synthesis!r}; choose one of {list(SYNTHESES)}"
            )
        if self.n_components is not None and not (
                isinstance(self.n_components, int) and not isinstance(self.n_components, bool)
                and self.n_components >= 2):
            raise ParameterError(f"n_components must be an integer >= 2, or None for as many "
                                 f"as the length needs, got {self.n_components!r}")
        if self.wavelength_min >= self.wavelength_max:
            raise ParameterError(
                f"wavelength_min ({self.wavelength_min} m) must be below "
                f"wavelength_max ({self.wavelength_max} m)"
            )
        if not (math.isfinite(self.smoothing_length) and self.smoothing_length >= 0):
            raise ParameterError(
                f"smoothing_length must be >= 0 m, got {self.smoothing_length!r}"
            )
        if not (math.isfinite(self.cross_level_sigma) and self.cross_level_sigma >= 0):
            raise ParameterError(
                f"cross_level_sigma must be >= 0 m, got {self.cross_level_sigma!r}"
            )
        if self.sigma > 0.05:
            raise ParameterError(
                f"sigma = {self.sigma!r} m is not a track irregularity (UIC 518 values are "
                "1-3 mm); give it in metres, e.g. 1.4e-3"
            )

    @classmethod
    def for_quality(cls, quality: str, **kwargs) -> TrackSettings:
        """Settings for a UIC 518 quality index ``"QN1"`` or ``"QN2"`` (120-160 km/h).

        Parameters
        ----------
        quality : {"QN1", "QN2"}
            Quality index (1.4 mm or 1.7 mm).
        **kwargs
            Other :class:`TrackSettings` fields.
        """
        key = quality.upper()
        if key not in QUALITY_SIGMA:
            raise ParameterError(f"unknown track quality {quality!r}; choose QN1 or QN2")
        return cls(sigma=QUALITY_SIGMA[key], **kwargs)

    @property
    def component_count(self) -> int:
        """Number of spectral components: ``n_components``, or for None the fewest
        whose spacing is at most ``2 pi / length`` (the track does not repeat within
        ``length``)."""
        if self.n_components is not None:
            return self.n_components
        span = 1.0 / self.wavelength_min - 1.0 / self.wavelength_max  # [cycles/m]
        # The small tolerance keeps an exact multiple from rounding up one component.
        return max(2, math.ceil(span * self.length - 1e-9) + 1)

    @property
    def period(self) -> float:
        """Length after which the synthesised track repeats, ``2 pi / dOmega`` [m]."""
        span = 1.0 / self.wavelength_min - 1.0 / self.wavelength_max  # [cycles/m]
        return (self.component_count - 1) / span

    @property
    def wavenumbers(self) -> np.ndarray:
        """``Omega_p = Omega_0 + p dOmega``, p = 0..N [rad/m], shape (component_count,)."""
        lo, hi = 2 * math.pi / self.wavelength_max, 2 * math.pi / self.wavelength_min
        return np.linspace(lo, hi, self.component_count)

    @property
    def amplitudes(self) -> np.ndarray:
        """Paper amplitudes ``U_p = sqrt(PSD(Omega_p) dOmega / pi)`` of eq. (42) [m]."""
        w = self.wavenumbers
        return np.sqrt(vertical_psd(w, quality_constant(self.sigma)) * (w[1] - w[0]) / math.pi)

    @property
    def cross_level_amplitudes(self) -> np.ndarray:
        """Amplitudes of the cross-level components [m], same rule as eq. (42)."""
        w = self.wavenumbers
        if self.cross_level_sigma == 0:
            return np.zeros_like(w)
        A = CROSS_LEVEL.constant(self.cross_level_sigma)
        return np.sqrt(cross_level_psd(w, A) * (w[1] - w[0]) / math.pi)

    def to_dict(self) -> dict:
        """Settings as a plain dict (SI units)."""
        from dataclasses import asdict

        return asdict(self)


def _draw(rng: np.random.Generator, amplitudes: np.ndarray, synthesis: str) -> np.ndarray:
    n = amplitudes.size
    if synthesis == "paper":
        return amplitudes * np.exp(1j * rng.uniform(-math.pi, math.pi, n))
    # Gaussian process: E|a_p|^2 = U_p^2, so each component keeps the variance U_p^2 / 2.
    return amplitudes * (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / math.sqrt(2)


@dataclass(frozen=True)
class TrackProfile:
    """One realisation of the irregularity of both rails.

    Attributes
    ----------
    settings : TrackSettings
    seed : int or None
    wavenumbers : ndarray, shape (P,)
        ``Omega_p`` [rad/m].
    vertical : ndarray, shape (P,), complex
        Complex amplitudes ``a_p`` of the vertical level [m].
    cross_level : ndarray, shape (P,), complex
        Complex amplitudes of the cross-level ``eta_2 - eta_1`` [m].
    """

    settings: TrackSettings
    seed: int | None
    wavenumbers: np.ndarray
    vertical: np.ndarray
    cross_level: np.ndarray = field(repr=False)

    @property
    def rails(self) -> np.ndarray:
        """Complex amplitudes of rail 1 and rail 2, shape (2, P) [m]."""
        return np.stack([self.vertical - 0.5 * self.cross_level,
                         self.vertical + 0.5 * self.cross_level])

    def unsmoothed(self, x: np.ndarray, derivative: bool = False) -> np.ndarray:
        """Both rails' profiles without eq. (44), by direct summation.

        Parameters
        ----------
        x : ndarray, shape (n,)
            Positions [m].
        derivative : bool
            Return ``d eta / dx`` [m/m] instead of ``eta`` [m].

        Returns
        -------
        ndarray, shape (2, n)
        """
        coeffs = self.rails
        if derivative:
            coeffs = coeffs * (1j * self.wavenumbers)
        phase = np.exp(1j * np.outer(self.wavenumbers, np.asarray(x, dtype=float)))
        return (coeffs @ phase).real

    def evaluate(self, x: np.ndarray) -> np.ndarray:
        """Both rails' irregularity at positions ``x`` [m], smoothing included.

        Parameters
        ----------
        x : ndarray, shape (n,)
            Positions along the track [m].

        Returns
        -------
        ndarray, shape (2, n)
            ``eta_1(x)``, ``eta_2(x)`` [m]; zero for ``x <= 0``.
        """
        f, _ = smoothing(x, self.settings.smoothing_length)
        return f * self.unsmoothed(x)

    def wheel_inputs(self, time: np.ndarray, speed: float, wheelbase: float
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Irregularity under each wheel and its time derivative.

        This is where spatial becomes temporal: ``x_j(t) = V t - (j - 1) 2 a_b``.

        Parameters
        ----------
        time : ndarray, shape (n,)
            Equally spaced instants [s], starting when the leading wheelset is at x = 0.
        speed : float
            Running speed V [m/s].
        wheelbase : float
            ``2 a_b`` [m]: the trailing wheelset sees the same track later.

        Returns
        -------
        u, udot : ndarray, shape (4, n)
            Irregularity [m] and its rate [m/s] under wheels 11, 12, 21, 22.
        """
        time = np.asarray(time, dtype=float)
        n = time.size
        dt = time[1] - time[0] if n > 1 else 1.0
        dx = speed * dt
        u = np.empty((4, n))
        udot = np.empty((4, n))
        # With both rails alike (no cross-level) one rail is computed and copied.
        coeffs = self.rails if np.any(self.cross_level) else self.vertical[None]
        rows = np.vstack([coeffs, coeffs * (1j * self.wavenumbers)])
        k = coeffs.shape[0]
        starts = [speed * time[0] - j * wheelbase for j in range(2)]
        # Both wheelsets in one transform: the same grid, each row with its own start.
        sums = cosine_sum(np.vstack([rows, rows]), self.wavenumbers,
                          np.repeat(starts, rows.shape[0]), dx, n)
        for j, x0 in enumerate(starts):
            f, df = smoothing(x0 + dx * np.arange(n), self.settings.smoothing_length)
            s, ds = sums[2 * j * k:(2 * j + 1) * k], sums[(2 * j + 1) * k:(2 * j + 2) * k]
            u[2 * j:2 * j + 2] = f * s
            udot[2 * j:2 * j + 2] = speed * (df * s + f * ds)
        return u, udot


def synthesise(settings: TrackSettings | None = None, seed: int | None = 0) -> TrackProfile:
    """Draw one realisation of the track irregularities.

    Parameters
    ----------
    settings : TrackSettings, optional
        Defaults to the paper's QN1 track (1.4 mm, 300 components, 3-120 m).
    seed : int or None
        Seed of ``numpy.random.default_rng``; the same seed gives the same track.
        The vertical level and the cross-level use independent child streams.

    Returns
    -------
    TrackProfile
    """
    s = settings or TrackSettings()
    if seed is not None and (not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    vertical_rng, cross_rng = (np.random.default_rng(c) for c in
                               np.random.SeedSequence(seed).spawn(2))
    vertical = _draw(vertical_rng, s.amplitudes, s.synthesis)
    cross = _draw(cross_rng, s.cross_level_amplitudes, s.synthesis)
    return TrackProfile(settings=s, seed=seed, wavenumbers=s.wavenumbers,
                        vertical=vertical, cross_level=cross)
