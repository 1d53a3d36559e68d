"""What the records carry: an upper bound on any detector's power, from the spectra.

For stationary Gaussian records the sampled accelerations at ``n`` points are
described by their spectral density matrix ``S(f)`` (``n x n``, two-sided,
``f`` in ``[-fs/2, fs/2]``).  Whittle's approximation makes the periodogram
ordinates at the Fourier frequencies ``k / T`` of a record of duration ``T``
independent complex Gaussian vectors with covariance ``S(f_k)``, so the
log-likelihood ratio (LLR) of two such processes is a sum of ``T fs / 2``
independent terms with, per unit bandwidth, mean and variance in closed form
through the generalised eigenvalues ``lambda`` of ``(S_0, S_1)``:

* under ``H0`` (healthy, ``S_0``): mean ``-KL(0||1)``, ``KL(0||1) = T int_0^{fs/2}
  sum (lambda - 1 - ln lambda) df`` (the same as ``T int_{-fs/2}^{fs/2} 1/2 [tr(S_1^-1
  S_0) - n - ln det(S_1^-1 S_0)] df``), variance ``T int_0^{fs/2} sum (lambda - 1)^2 df``;
* under ``H1`` (faulty, ``S_1``): mean ``+KL(1||0)`` with ``1 / lambda`` in place of
  ``lambda``, variance ``T int_0^{fs/2} sum (1 / lambda - 1)^2 df``.

With the LLR taken as Gaussian, the Neyman-Pearson (NP) test of size ``alpha``
has power ``P_D = 1 - Phi((mu_0 + sigma_0 z_{1-alpha} - mu_1) / sigma_1)``; that
fails where a few bins dominate ``var_0``, so :func:`np_power` uses by default the
saddlepoint of the LLR's exact Whittle law (a constant plus weighted exponentials,
:class:`LlrMoments`).

Finite records.  Whittle's figures are asymptotic.  With the four frame corners
the evidence lies partly in a direction of frame motion the track hardly drives,
and on short records a periodogram leaks the strong directions into it: on
generated 500 m records at 60 km/h a Hann-tapered Whittle statistic reached 0.365
where the Whittle NP power is 0.99999 (``analysis/detection_bound.py --mc``; on
5 km records, and at 100 km/h on 500 m, it detected 200/200 as predicted).

Why a bound.  A detector must hold its false-alarm rate at ``alpha`` for every
healthy bogie of the family, and detect the fault.  Against one faulty process
``F`` and any single healthy member ``theta``, no test of size ``alpha`` under
``theta`` is more powerful than the NP test of ``theta`` against ``F`` (the NP
lemma).  A test that holds size ``alpha`` over the whole family holds it at
``theta`` in particular, so its power against ``F`` is at most
``min_theta P_NP(theta, F)``: the power against the *least-favourable healthy
member* (:func:`least_favourable`).  Fixing the faulty bogie at one nominal
point (Table 1, a stated sigma and cross-level, exact speed) and letting the
healthy one move over the family's box gives the simplest defensible bound; the
faulty bogie may itself sit anywhere in the family, which can only make things
harder.  The bound is loose in the detector's favour in three more ways: the
minimum over single members, not over mixtures of them (the least-favourable
*distribution* gives a smaller, still valid bound); detection only, not also
isolating which damper failed; and the records taken as stationary Gaussian
with exactly the model's spectra (no model error for the detector).  It is an
asymptotic (Whittle, Gaussian LLR) figure, not a finite-sample theorem; the
tests and ``analysis/detection_bound.py`` check it by Monte Carlo on the
package's own records.

The spectra are those of the records :func:`damperwatch.datasets.generate.record_for`
writes:

* the track is a sum of sinusoids over the wavelengths 3-120 m only
  (:class:`~damperwatch.simulators.track.TrackSettings`), Gaussian amplitudes and
  as many lines as the length needs, so the vertical level ``v`` and the
  cross-level ``c`` are independent Gaussian processes with the two-sided
  temporal PSD ``Phi(2 pi |f| / V) / (2 V)`` for ``V / 120 m <= |f| <= V / 3 m``
  and *nothing* outside that band;
* the simulator is exact (closed-form steady state plus the modal transient), so
  the track-driven accelerations are the continuous ones sampled; since the
  band stops at ``V / 3 m <= fs / 4`` (``MIN_SAMPLES_PER_WAVE``), no alias of it
  falls into ``[-fs/2, fs/2]``: the images ``k fs`` add exactly nothing;
* the sensor noise is white per sample with standard deviation
  ``sqrt(noise_abs^2 + (noise_rel rms)^2)`` per point, ``rms`` the channel's
  clean RMS (here its expected value), i.e. a flat two-sided PSD ``std^2 / fs``.

Array convention: frequencies first, then points: ``S[f, i, j]``.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.dofs import CORNERS, POINTS
from damperwatch.simulators.frequency_response import track_response
from damperwatch.simulators.parameters import BogieParameters, DamperState
from damperwatch.simulators.spectrum import CROSS_LEVEL, VERTICAL

__all__ = [
    "DEFAULT_PANEL_HZ",
    "FINE_WINDOW_HZ",
    "HealthyFamily",
    "LeastFavourable",
    "LlrMoments",
    "RecordModel",
    "analysed_duration",
    "faulty_model",
    "least_favourable",
    "least_favourable_pair",
    "llr_moments",
    "np_power",
    "spectral_matrix",
    "whittle_frequencies",
    "whittle_llr",
]

#: Gauss-Legendre nodes per panel of the frequency quadrature.
_GL_ORDER = 8
#: Default panel width [Hz] inside the track band.  The frame modes in the band
#: (bounce/pitch/roll, 5-10 Hz) have damping ratios near 0.2, so their peaks are
#: about 2 Hz wide; the sharp features are elsewhere (see :data:`FINE_WINDOW_HZ`).
DEFAULT_PANEL_HZ = 0.25
#: Half-width [Hz] of the windows refined 8 times around the wheelbase
#: frequencies ``(2k + 1) V / (4 a_b)``: there the leading and trailing wheelsets'
#: inputs cancel in bounce, one process has a near-null direction the other has
#: not, and ``var_1`` has a peak a few hundredths of a hertz wide.  With them,
#: halving the panels changes every moment by < 1e-5 relative
#: (tests/test_detection_bound.py); without them ``var_1`` moved by 1 %.
FINE_WINDOW_HZ = 0.4


@dataclass(frozen=True)
class RecordModel:
    """Everything that fixes the spectra of one kind of record.

    Parameters
    ----------
    params : BogieParameters
        The bogie and track of the record (true values).
    damper : DamperState
        Damping and spring fraction of each corner.
    speed_kmh : float
        True running speed [km/h].
    sigma : float
        Standard deviation of the vertical level over 3-25 m [m].
    cross_level : float
        Standard deviation of the cross-level over 3-25 m [m]; 0 for rails alike.
    noise_abs : float
        Absolute sensor noise std [m/s^2].
    noise_rel : float
        Relative sensor noise std, fraction of the channel's clean RMS.
    wavelength_min, wavelength_max : float
        Wavelength band of the synthesis [m] (the generator's 3 m and 120 m).
    noise_scale : tuple of 5 float
        Factor on each point's noise variance (``POINTS`` order), 1 by default: the
        generator's noise follows each record's *realised* RMS, which varies from
        record to record (about +/-7 % in variance over 500 m at 100 km/h).
    """

    params: BogieParameters = field(default_factory=BogieParameters)
    damper: DamperState = field(default_factory=DamperState)
    speed_kmh: float = 100.0
    sigma: float = 1.6e-3
    cross_level: float = 0.5e-3
    noise_abs: float = 0.02
    noise_rel: float = 0.02
    wavelength_min: float = 3.0
    wavelength_max: float = 120.0
    noise_scale: tuple[float, ...] = (1.0,) * len(POINTS)

    def __post_init__(self) -> None:
        for name in ("speed_kmh", "sigma", "wavelength_min", "wavelength_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be > 0, got {value!r}")
        for name in ("cross_level", "noise_abs", "noise_rel"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"{name} must be >= 0, got {value!r}")
        if self.noise_abs == 0 and self.noise_rel == 0:
            raise ParameterError(
                "the records need sensor noise (noise_abs or noise_rel > 0): "
                "without it the spectra are singular and every KL infinite"
            )

    @property
    def speed(self) -> float:
        """True speed V [m/s]."""
        return self.speed_kmh / 3.6

    @property
    def band(self) -> tuple[float, float]:
        """Temporal band [Hz] the track excites, ``(V / wavelength_max, V / wavelength_min)``."""
        return self.speed / self.wavelength_max, self.speed / self.wavelength_min


@functools.cache
def _unit_constant(spectrum: str) -> float:
    """``A`` [m rad] of a spectrum for sigma = 1 m (``A`` scales with sigma^2); the
    cross-level's is a quadrature, too slow to repeat at every evaluation."""
    return {"vertical": VERTICAL, "cross-level": CROSS_LEVEL}[spectrum].constant(1.0)


def _track_part(frequency: np.ndarray, model: RecordModel) -> np.ndarray:
    """Two-sided track-driven spectral matrix at all five points, (n, 5, 5) [(m/s^2)^2/Hz]."""
    f = np.abs(np.asarray(frequency, dtype=float))
    lo, hi = model.band
    inside = (f >= lo) & (f <= hi)
    out = np.zeros((f.size, len(POINTS), len(POINTS)), dtype=complex)
    if not inside.any():
        return out
    v = model.speed
    wavenumber = 2 * math.pi * f[inside] / v  # the one temporal -> spatial step [rad/m]
    hv, hc = track_response(wavenumber, v, model.params, model.damper)
    # Paper normalisation: variance = (1 / 2 pi) int Phi dOmega over Omega > 0, i.e. a
    # two-sided temporal PSD Phi(2 pi |f| / V) / (2 V) [m^2/Hz].
    s_v = VERTICAL.psd(wavenumber, model.sigma**2 * _unit_constant("vertical")) / (2 * v)
    part = s_v[:, None, None] * hv[:, :, None] * hv[:, None, :].conj()
    if model.cross_level > 0:
        s_c = CROSS_LEVEL.psd(wavenumber, model.cross_level**2 * _unit_constant("cross-level")) / (
            2 * v
        )
        part = part + s_c[:, None, None] * hc[:, :, None] * hc[:, None, :].conj()
    # S(-f) = conj(S(f)) for a real process.
    negative = np.asarray(frequency, dtype=float)[inside] < 0
    part[negative] = part[negative].conj()
    out[inside] = part
    return out


def _panels(
    edges: Sequence[float], panel_hz: float, fine: Sequence[float] = ()
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights over the intervals between sorted ``edges``.

    Within :data:`FINE_WINDOW_HZ` of a frequency in ``fine`` the panels are 8 times
    narrower.
    """
    lo, hi = edges[0], edges[-1]
    windows = [
        (max(lo, c - FINE_WINDOW_HZ), min(hi, c + FINE_WINDOW_HZ))
        for c in fine
        if lo < c + FINE_WINDOW_HZ and c - FINE_WINDOW_HZ < hi
    ]
    cuts = sorted({*edges, *(e for w in windows for e in w)})
    x, w = np.polynomial.legendre.leggauss(_GL_ORDER)
    nodes, weights = [], []
    for a, b in itertools.pairwise(cuts):
        if b <= a:
            continue
        mid = 0.5 * (a + b)
        width = panel_hz / 8 if any(u <= mid <= v for u, v in windows) else panel_hz
        m = max(1, math.ceil((b - a) / width))
        left = a + (b - a) * np.arange(m) / m
        h = (b - a) / m
        nodes.append((left[:, None] + h * (x[None] + 1) / 2).ravel())
        weights.append(np.broadcast_to(h * w / 2, (m, _GL_ORDER)).ravel())
    if not nodes:
        return np.empty(0), np.empty(0)
    return np.concatenate(nodes), np.concatenate(weights)


def _wheelbase_frequencies(model: RecordModel) -> list[float]:
    """``(2k + 1) V / (4 a_b)`` [Hz] inside the model's band."""
    lo, hi = model.band
    step = model.speed / (4 * model.params.a_b)
    return [f for f in step * (2 * np.arange(int(hi / step) + 1) + 1) if lo <= f <= hi]


def _noise_from_track(model: RecordModel, track: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per-sample noise variance at the five points [(m/s^2)^2] from the track part on
    quadrature nodes covering the model's band (the expected clean mean square)."""
    mean_square = 2 * np.einsum("f,fii->i", weights, track).real  # both signs of f
    return (model.noise_abs**2 + model.noise_rel**2 * mean_square) * np.asarray(model.noise_scale)


def _noise_variance(model: RecordModel, panel_hz: float = DEFAULT_PANEL_HZ) -> np.ndarray:
    """Per-sample noise variance at the five points [(m/s^2)^2], from the expected RMS."""
    nodes, weights = _panels(model.band, panel_hz, _wheelbase_frequencies(model))
    return _noise_from_track(model, _track_part(nodes, model), weights)


def _point_rows(points: Sequence[str]) -> list[int]:
    unknown = [p for p in points if p not in POINTS]
    if unknown or not points:
        raise ParameterError(
            f"points must be a non-empty subset of {list(POINTS)}, got {list(points)}"
        )
    return [POINTS.index(p) for p in points]


def spectral_matrix(
    frequency: np.ndarray, model: RecordModel, fs: float, points: Sequence[str] = POINTS
) -> np.ndarray:
    """Two-sided spectral density matrix of the sampled accelerations.

    Parameters
    ----------
    frequency : ndarray, shape (n,)
        Frequencies [Hz] in ``[-fs/2, fs/2]``.
    model : RecordModel
        The records' bogie, track, speed and noise.
    fs : float
        Sampling rate [Hz]; the white noise's density is ``std^2 / fs``.
    points : sequence of str
        Reference points, a subset of ``POINTS``, in the order wanted.

    Returns
    -------
    ndarray, shape (n, n_points, n_points), complex
        ``S[f, i, j]`` [(m/s^2)^2/Hz], Hermitian positive definite; ``S(-f) =
        conj(S(f))``.  Its integral over ``[-fs/2, fs/2]`` is the covariance of
        one sample.
    """
    rows = _point_rows(points)
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    if np.any(np.abs(f) > fs / 2 * (1 + 1e-12)):
        raise ParameterError(f"frequencies must lie in [-fs/2, fs/2] = +/-{fs / 2:g} Hz")
    if model.band[1] > fs / 2:
        raise ParameterError(
            f"the track band reaches {model.band[1]:.2f} Hz, above the "
            f"Nyquist frequency {fs / 2:g} Hz: the records would alias"
        )
    s = _track_part(f, model)[:, rows][:, :, rows]
    noise = _noise_variance(model)[rows] / fs
    return s + np.eye(len(rows))[None] * noise[None, :, None]


@dataclass(frozen=True)
class LlrMoments:
    """Moments and exact structure of the Whittle log-likelihood ratio ``ln p_1 / p_0``.

    Under Whittle's approximation the LLR of one record is, exactly,
    ``Lambda = sum_j m_j [ln lambda_j - (lambda_j - 1) E_j]`` under ``H0`` and
    ``sum_j m_j [ln lambda_j - (1 - 1 / lambda_j) E_j]`` under ``H1``, with
    ``E_j`` independent unit exponentials (``|z|^2`` of a whitened complex bin),
    ``lambda_j`` the generalised eigenvalues of ``(S_0, S_1)`` at each frequency
    and ``m_j`` the number of Fourier bins they stand for.  :attr:`eigenvalues`
    and :attr:`dof` keep that structure for :func:`np_power`'s saddlepoint.

    Parameters
    ----------
    duration : float
        Record duration T [s] they are computed for.
    kl_01, kl_10 : float
        ``KL(H0 || H1)`` and ``KL(H1 || H0)`` [nats] over the record.
    var_0, var_1 : float
        Variance of the LLR under ``H0`` (healthy) and under ``H1`` (faulty) [nats^2].
    eigenvalues : ndarray, shape (k,)
        Generalised eigenvalues ``lambda_j`` (at the quadrature nodes, then the
        noise-only rest of the band).
    dof : ndarray, shape (k,)
        Fourier bins ``m_j`` each eigenvalue stands for (``T`` times its
        quadrature weight [Hz]).
    """

    duration: float
    kl_01: float
    kl_10: float
    var_0: float
    var_1: float
    eigenvalues: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    dof: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)

    @property
    def mean_0(self) -> float:
        """Mean of the LLR under ``H0``: ``-KL(0||1)``."""
        return -self.kl_01

    @property
    def mean_1(self) -> float:
        """Mean of the LLR under ``H1``: ``+KL(1||0)``."""
        return self.kl_10

    @property
    def j_divergence(self) -> float:
        """``KL(0||1) + KL(1||0)`` [nats]."""
        return self.kl_01 + self.kl_10

    def scaled(self, duration: float) -> LlrMoments:
        """The same spectra over another duration: every moment scales with T.

        Parameters
        ----------
        duration : float
            New record duration [s].
        """
        r = duration / self.duration
        return LlrMoments(
            duration,
            self.kl_01 * r,
            self.kl_10 * r,
            self.var_0 * r,
            self.var_1 * r,
            self.eigenvalues,
            self.dof * r,
        )

    def power(self, alpha: float = 0.01, method: str = "saddlepoint") -> float:
        """Neyman-Pearson power at size ``alpha`` (:func:`np_power`).

        Parameters
        ----------
        alpha : float
            False-alarm probability.
        method : {"saddlepoint", "gaussian", "monte-carlo"}
            See :func:`np_power`.
        """
        return np_power(self, alpha, method)


_METHODS = ("saddlepoint", "gaussian", "monte-carlo")


def _monte_carlo_power(m: LlrMoments, alpha: float, draws: int = 20000, seed: int = 0) -> float:
    """NP power by drawing the exact LLR law: ``m_j`` bins of an eigenvalue are a
    Gamma(``m_j``) sum of unit exponentials."""
    rng = np.random.default_rng(seed)
    lam, dof = m.eigenvalues, m.dof
    l0, l1 = np.zeros(draws), np.zeros(draws)
    for j in range(0, lam.size, 256):  # blocks keep the arrays small
        lj, dj = lam[j : j + 256], dof[j : j + 256]
        const = dj * np.log(lj)
        l0 += (const - (lj - 1) * rng.gamma(dj, 1.0, (draws, lj.size))).sum(1)
        l1 += (const - (1 - 1 / lj) * rng.gamma(dj, 1.0, (draws, lj.size))).sum(1)
    return float(np.mean(l1 > np.quantile(l0, 1 - alpha)))


def _gaussian_probit(m: LlrMoments, alpha: float) -> float:
    from scipy.stats import norm

    threshold = m.mean_0 + math.sqrt(m.var_0) * norm.isf(alpha)
    return (m.mean_1 - threshold) / max(math.sqrt(m.var_1), 1e-300)


def _saddlepoint_probit(m: LlrMoments, alpha: float) -> float:
    """``Phi^-1`` of the NP power, from Barndorff-Nielsen's ``r*`` for both tails.

    The cumulant generating function of the LLR under ``H0`` is
    ``K(s) = s C - sum m_j ln(1 + s a_j)``, ``a_j = lambda_j - 1``,
    ``C = sum m_j ln lambda_j``; under ``H1`` it is ``K(s + 1)`` (the LLR's
    tilting identity), so one saddlepoint ``s`` (``K'(s) = t``) serves the size
    at threshold ``t`` and ``s - 1`` the power.
    """
    from scipy.optimize import brentq
    from scipy.stats import norm

    lam, dof = m.eigenvalues, m.dof
    if lam.size == 0:
        raise ParameterError("these moments carry no eigenvalues; use method='gaussian'")
    a = lam - 1.0
    c = float(dof @ np.log(lam))
    s_hi = 1.0 / (1.0 - lam.min()) if lam.min() < 1 else math.inf

    def cgf(s: float) -> tuple[float, float, float]:
        q = 1.0 + s * a
        return (s * c - float(dof @ np.log(q)), c - float(dof @ (a / q)), float(dof @ (a / q) ** 2))

    def r_star(s: float) -> float:
        k, k1, k2 = cgf(s)
        w = math.sqrt(max(2.0 * (s * k1 - k), 0.0))
        u = s * math.sqrt(k2)
        return w + math.log(u / w) / w if w > 0 and u > 0 else w

    z = norm.isf(alpha)
    hi = min(s_hi * (1 - 1e-9), 1e6)
    lo = min(0.5 / math.sqrt(max(m.var_0, 1e-300)), 0.5 * hi)
    while r_star(lo) > z and lo > 1e-12:
        lo *= 0.1
    if r_star(hi) < z:  # the processes are nearly identical: power ~ alpha
        return -z
    s = brentq(lambda x: r_star(x) - z, lo, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps)
    k, t, k2 = cgf(s)
    s1 = s - 1.0
    w2 = max(2.0 * (s * t - k) - 2.0 * t, 0.0)
    w1 = math.copysign(math.sqrt(w2), s1)
    u1 = s1 * math.sqrt(k2)
    if abs(w1) < 1e-6 or u1 / w1 <= 0:
        return -w1
    return -(w1 + math.log(u1 / w1) / w1)


def np_power(moments: LlrMoments, alpha: float = 0.01, method: str = "saddlepoint") -> float:
    """Power of the Neyman-Pearson (Whittle LLR) test at size ``alpha``.

    Parameters
    ----------
    moments : LlrMoments
        LLR moments (and, for the saddlepoint, eigenvalues) under both hypotheses.
    alpha : float
        False-alarm probability, in (0, 1).
    method : {"saddlepoint", "gaussian", "monte-carlo"}
        ``"gaussian"``: the LLR taken as Gaussian, ``P_D = 1 - Phi((mu_0 + sigma_0
        z_{1-alpha} - mu_1) / sigma_1)``.  Good when many comparable bins carry
        the evidence; badly wrong when a few bins with ``lambda >> 1`` dominate
        ``var_0`` (e.g. a band edge where one process has track and the other
        only noise: ``var_0`` is then huge, the Gaussian threshold absurdly high,
        and the power comes out near 0 although the test separates the two
        perfectly).  ``"saddlepoint"`` (default): the exact LLR law (a constant
        plus independent exponentials, :class:`LlrMoments`) through
        Barndorff-Nielsen's ``r*`` saddlepoint formula for both the threshold
        and the power, accurate in the tails for such sums -- but not when
        eigenvalues far above *and* far below 1 both carry weight (two records
        at speeds 0.1-3 % apart, whose band edges differ: there it gave 0.0000
        where the exact law gives 0.22).  ``"monte-carlo"``: 20000 draws of that
        exact law (seeded; the 1 % quantile of 20000 draws), for such cases.

    Returns
    -------
    float
        Detection probability in [0, 1].
    """
    from scipy.stats import norm

    if not 0 < alpha < 1:
        raise ParameterError(f"alpha must be in (0, 1), got {alpha!r}")
    if method not in _METHODS:
        raise ParameterError(f"unknown method {method!r}; choose one of {list(_METHODS)}")
    if method == "monte-carlo":
        return _monte_carlo_power(moments, alpha)
    probit = _gaussian_probit if method == "gaussian" else _saddlepoint_probit
    return float(norm.cdf(probit(moments, alpha)))


def _eigenvalues(s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
    """Generalised eigenvalues of ``(S_0, S_1)`` (those of ``S_1^-1 S_0``), shape (n_f, n)."""
    chol = np.linalg.cholesky(s1)
    a = np.linalg.solve(chol, s0)  # L^-1 S0
    a = np.linalg.solve(chol, a.conj().transpose(0, 2, 1))  # L^-1 S0 L^-H (S0 Hermitian)
    return np.linalg.eigvalsh(0.5 * (a + a.conj().transpose(0, 2, 1)))


def _moment_densities(lam: np.ndarray) -> np.ndarray:
    """Per-frequency [KL01, KL10, var0, var1] densities from the generalised eigenvalues."""
    log = np.log(lam)
    return np.stack(
        [
            (lam - 1 - log).sum(-1),
            (1 / lam - 1 + log).sum(-1),
            ((lam - 1) ** 2).sum(-1),
            ((1 / lam - 1) ** 2).sum(-1),
        ],
        axis=-1,
    )


class _Cache:
    """Spectra of one model on one node set, kept while an optimisation reuses them."""

    def __init__(self) -> None:
        self.key = None
        self.value = None

    def get(
        self, model: RecordModel, nodes: np.ndarray, weights: np.ndarray, fs: float, rows: tuple
    ) -> tuple[np.ndarray, np.ndarray]:
        key = (model, nodes.tobytes(), fs, rows)
        if self.key != key:
            self.key, self.value = key, _spectra_on(model, nodes, weights, fs, rows)
        return self.value


def _spectra_on(
    model: RecordModel, nodes: np.ndarray, weights: np.ndarray, fs: float, rows: tuple
) -> tuple[np.ndarray, np.ndarray]:
    """``S`` at quadrature nodes covering the model's band, and its noise variances.

    The nodes must cover the model's band exactly (its edges are panel edges),
    so the same quadrature gives the expected clean mean square for the noise.
    """
    track = _track_part(nodes, model)
    noise = _noise_from_track(model, track, weights)[list(rows)]
    s = track[:, rows][:, :, rows] + np.eye(len(rows))[None] * (noise / fs)[None, :, None]
    return s, noise


def llr_moments(
    healthy: RecordModel,
    faulty: RecordModel,
    fs: float,
    duration: float,
    points: Sequence[str] = POINTS,
    panel_hz: float = DEFAULT_PANEL_HZ,
) -> LlrMoments:
    """Whittle moments of the LLR of ``faulty`` (H1) against ``healthy`` (H0).

    The integral over ``[0, fs/2]`` is split at both models' band edges: inside
    the bands Gauss-Legendre panels, outside both only the white noise, whose
    contribution is its width times a constant.

    Parameters
    ----------
    healthy : RecordModel
        Null hypothesis ``H0``.
    faulty : RecordModel
        Alternative ``H1``.
    fs : float
        Sampling rate [Hz].
    duration : float
        Record duration T [s] (the analysed part; see :func:`analysed_duration`).
    points : sequence of str
        Reference points used.
    panel_hz : float
        Width of the quadrature panels [Hz].

    Returns
    -------
    LlrMoments
    """
    return _llr_moments(healthy, faulty, fs, duration, points, panel_hz, None)


def _llr_moments(
    healthy: RecordModel,
    faulty: RecordModel,
    fs: float,
    duration: float,
    points: Sequence[str],
    panel_hz: float,
    _cache: _Cache | None,
) -> LlrMoments:
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration must be > 0 s, got {duration!r}")
    rows = tuple(_point_rows(points))
    for model in (healthy, faulty):
        if model.band[1] > fs / 2:
            raise ParameterError(
                f"the track band reaches {model.band[1]:.2f} Hz, above the "
                f"Nyquist frequency {fs / 2:g} Hz"
            )
    edges = sorted({*healthy.band, *faulty.band})
    nodes, weights = _panels(
        edges, panel_hz, _wheelbase_frequencies(healthy) + _wheelbase_frequencies(faulty)
    )
    s1, n1 = (
        _cache.get(faulty, nodes, weights, fs, rows)
        if _cache is not None
        else _spectra_on(faulty, nodes, weights, fs, rows)
    )
    s0, n0 = _spectra_on(healthy, nodes, weights, fs, rows)
    lam_in = _eigenvalues(s0, s1)
    # Outside both bands only the white noise: a constant density over the rest of [0, fs/2].
    lam_out = n0 / n1
    width = fs / 2 - (edges[-1] - edges[0])
    kl01, kl10, v0, v1 = duration * (
        weights @ _moment_densities(lam_in) + width * _moment_densities(lam_out[None])[0]
    )
    # The LLR is a constant plus independent exponentials; each eigenvalue of a node
    # stands for duration * weight Fourier bins (degrees of freedom of a complex bin).
    eig = np.concatenate([lam_in.ravel(), lam_out])
    dof = duration * np.concatenate(
        [np.repeat(weights, lam_in.shape[1]), np.full(lam_out.size, width)]
    )
    keep = dof > 0
    return LlrMoments(
        float(duration),
        float(kl01),
        float(kl10),
        float(v0),
        float(v1),
        eigenvalues=eig[keep],
        dof=dof[keep],
    )


def whittle_frequencies(n_samples: int, fs: float) -> np.ndarray:
    """Positive Fourier frequencies [Hz] of a record, ``k fs / n`` for ``k = 1 ..
    (n - 1) // 2``: the bins :func:`whittle_llr` uses.

    Parameters
    ----------
    n_samples : int
        Samples of the record.
    fs : float
        Sampling rate [Hz].
    """
    return np.arange(1, (n_samples - 1) // 2 + 1) * fs / n_samples


def whittle_llr(
    x: np.ndarray, fs: float, s0: np.ndarray, s1: np.ndarray, use: np.ndarray | None = None
) -> float:
    """Whittle log-likelihood ratio ``ln p_1 / p_0`` of one record, Hann-tapered.

    A rectangular window leaks the strong track band into the weak directions of the
    frame's motion (on 500 m records the LLR's mean came out 12-14 % off, its sd
    1.7-2.0 times too high), so the periodogram is Hann-tapered: the mean is
    unchanged and the variance of the sum grows by ``n sum w^4 / (sum w^2)^2``
    (35/18 for Hann) over the moments of :func:`llr_moments`.

    Parameters
    ----------
    x : ndarray, shape (n_points, n_samples)
        The record's accelerations [m/s^2] (analysed part).
    fs : float
        Sampling rate [Hz].
    s0, s1 : ndarray, shape (n_bins, n_points, n_points)
        Spectral matrices of ``H0`` and ``H1`` (:func:`spectral_matrix`) at
        ``whittle_frequencies(n_samples, fs)``, or at its bins ``use`` if given.
    use : ndarray of bool, shape (len(whittle_frequencies(n_samples, fs)),), optional
        The bins summed (e.g. without those next to a band edge).

    Returns
    -------
    float
        The LLR [nats].
    """
    from scipy.signal.windows import hann

    n = x.shape[1]
    w = hann(n, sym=False)
    spec = np.fft.rfft(x * w, axis=1) / np.sqrt(fs * np.sum(w**2))
    X = spec[:, 1 : (n - 1) // 2 + 1].T
    if use is not None:
        X = X[use]
    if s0.shape[0] != X.shape[0] or s1.shape[0] != X.shape[0]:
        raise ParameterError(
            f"s0 and s1 must be given at the record's {X.shape[0]} Fourier bins, "
            f"got {s0.shape[0]} and {s1.shape[0]}"
        )
    q0 = np.einsum("fi,fij,fj->f", X.conj(), np.linalg.inv(s0), X).real
    q1 = np.einsum("fi,fij,fj->f", X.conj(), np.linalg.inv(s1), X).real
    logdet = np.linalg.slogdet(s0)[1] - np.linalg.slogdet(s1)[1]
    return float(np.sum(logdet - q1 + q0))


def analysed_duration(length: float, model: RecordModel, smoothing_length: float = 100.0) -> float:
    """Duration [s] of a record's analysed part: ``length / V`` minus the lead-in.

    The detectors use the samples after ``analysis_start`` only
    (:func:`~damperwatch.simulators.simulate.lead_in_time`: the smoothed
    lead-in plus the decay of the slowest transient).

    Parameters
    ----------
    length : float
        Track length of the record [m].
    model : RecordModel
        Bogie and speed (the lead-in depends on the slowest mode).
    smoothing_length : float
        ``L0`` of the track synthesis [m].
    """
    from damperwatch.simulators.simulate import lead_in_time
    from damperwatch.simulators.track import TrackSettings

    track = TrackSettings(length=length, smoothing_length=smoothing_length)
    return length / model.speed - lead_in_time(model.speed_kmh, model.params, model.damper, track)


@dataclass(frozen=True)
class HealthyFamily:
    """The box of healthy records a detector must not alarm on.

    A member is given by ``x`` in ``[-1, 1]^d`` (:attr:`names` order) and a
    track factor: each bogie parameter is ``nominal * (1 + width x)``, each
    corner's damping and spring fraction ``1 + tolerance x``, the true speed
    ``V (1 + speed_error x)``, sigma and cross-level linear over their ranges.

    Parameters
    ----------
    nominal : BogieParameters
        Centre of the box (Table 1 by default).
    widths : mapping of str to float
        Relative half-width per bogie parameter.
    damper_tolerance, spring_tolerance : float
        Relative half-width of each corner's damping and spring fraction.
    track_factors : tuple of float
        Allowed ``track_factor`` values (discrete: each is optimised separately).
    sigma : (float, float)
        Range of the vertical-level sigma [m].
    cross_level : (float, float)
        Range of the cross-level sigma [m].
    speed_error : float
        Relative half-width of the true speed around the logged one.
    noise_abs, noise_rel : float
        Sensor noise of the records.
    noise_tolerance : float
        Relative half-width of a per-point factor on the noise variance (0: the
        expected-RMS noise exactly; then the family has no noise coordinates).
    """

    nominal: BogieParameters = field(default_factory=BogieParameters)
    widths: Mapping[str, float] = field(default_factory=dict)
    damper_tolerance: float = 0.05
    spring_tolerance: float = 0.05
    track_factors: tuple[float, ...] = (1.0, 2.0)
    sigma: tuple[float, float] = (1.0e-3, 2.2e-3)
    cross_level: tuple[float, float] = (0.0, 1.0e-3)
    speed_error: float = 0.03
    noise_abs: float = 0.02
    noise_rel: float = 0.02
    noise_tolerance: float = 0.0

    @classmethod
    def from_conditions(cls, conditions: Mapping | None = None) -> HealthyFamily:
        """The family of a ``DatasetSpec`` keyword dict (default ``HARD_CONDITIONS``).

        Parameters
        ----------
        conditions : mapping, optional
            ``DatasetSpec`` keywords as in :mod:`damperwatch.datasets.conditions`.
        """
        from damperwatch.datasets.conditions import HARD_CONDITIONS

        c = dict(HARD_CONDITIONS if conditions is None else conditions)
        special = dict(c.get("perturbation_widths", {}))
        widths = {
            p: special.get(p, c.get("parameter_perturbation", 0.0)) for p in c.get("perturbed", ())
        }
        sigma, cross = c["sigma"], c["cross_level"]
        return cls(
            widths=widths,
            damper_tolerance=c.get("damper_tolerance", 0.0),
            spring_tolerance=c.get("spring_tolerance", 0.0),
            track_factors=tuple(c.get("track_factors") or (2.0,)),
            sigma=(sigma.low, sigma.high),
            cross_level=(cross.low, cross.high),
            speed_error=c.get("speed_error", 0.0),
            noise_abs=c.get("noise_abs", 0.0),
            noise_rel=c.get("noise_rel", 0.0),
        )

    @property
    def names(self) -> tuple[str, ...]:
        """Coordinates of ``x``: parameters, damping and spring per corner, speed, sigma,
        cross-level."""
        return (
            *self.widths,
            *(f"damping_{c}" for c in CORNERS),
            *(f"spring_{c}" for c in CORNERS),
            "speed",
            "sigma",
            "cross_level",
            *((f"noise_{p}" for p in POINTS) if self.noise_tolerance > 0 else ()),
        )

    def member(self, x: np.ndarray, track_factor: float, speed_kmh: float) -> RecordModel:
        """The healthy record model at ``x``.

        Parameters
        ----------
        x : ndarray, shape (len(names),)
            Position in the box, each coordinate in [-1, 1].
        track_factor : float
            One of :attr:`track_factors`.
        speed_kmh : float
            Logged speed [km/h] (the centre of the true-speed range).
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (len(self.names),):
            raise ParameterError(f"x must have shape ({len(self.names)},), got {x.shape}")
        k = len(self.widths)
        nominal = self.nominal.to_dict()
        changes = {
            p: nominal[p] * (1 + w * float(u)) for (p, w), u in zip(self.widths.items(), x[:k])
        }
        params = self.nominal.with_changes(**changes, track_factor=float(track_factor))
        d = 1 + self.damper_tolerance * x[k : k + 4]
        s = 1 + self.spring_tolerance * x[k + 4 : k + 8]
        damper = DamperState(
            dict(zip(CORNERS, d.tolist())), dict(zip(CORNERS, s.tolist())), allow_above_one=True
        )
        u_speed, u_sigma, u_cross = x[k + 8 : k + 11]
        scale = (
            tuple((1 + self.noise_tolerance * x[k + 11 : k + 16]).tolist())
            if self.noise_tolerance > 0
            else (1.0,) * len(POINTS)
        )
        return RecordModel(
            params=params,
            damper=damper,
            speed_kmh=speed_kmh * (1 + self.speed_error * u_speed),
            sigma=self.sigma[0] + (self.sigma[1] - self.sigma[0]) * (u_sigma + 1) / 2,
            cross_level=self.cross_level[0]
            + (self.cross_level[1] - self.cross_level[0]) * (u_cross + 1) / 2,
            noise_abs=self.noise_abs,
            noise_rel=self.noise_rel,
            noise_scale=scale,
        )

    def faulty_member(
        self, x: np.ndarray, track_factor: float, speed_kmh: float, damper: str, level: float
    ) -> RecordModel:
        """A faulty record of the family: :meth:`member` with one damper at ``level``.

        As the dataset generator makes it: the failed corner's damping fraction is
        ``level`` of the (perturbed) ``c_b``, without tolerance; its spring keeps its
        tolerance.

        Parameters
        ----------
        x : ndarray, shape (len(names),)
            Position in the box; the failed corner's damping coordinate is ignored.
        track_factor : float
            One of :attr:`track_factors`.
        speed_kmh : float
            Logged speed [km/h].
        damper : str
            Failed corner, ``"11"``, ``"12"``, ``"21"`` or ``"22"``.
        level : float
            Its remaining damping fraction.
        """
        if damper not in CORNERS:
            raise ParameterError(f"damper must be one of {list(CORNERS)}, got {damper!r}")
        model = self.member(x, track_factor, speed_kmh)
        damping = dict(zip(CORNERS, model.damper.damping))
        damping[damper] = float(level)
        stiffness = dict(zip(CORNERS, model.damper.stiffness))
        return replace(model, damper=DamperState(damping, stiffness, allow_above_one=True))

    def centre(self, model: RecordModel) -> np.ndarray:
        """``x`` of the member nearest ``model`` in sigma and cross-level, all else nominal.

        Parameters
        ----------
        model : RecordModel
            Usually the faulty record's model.
        """
        x = np.zeros(len(self.names))
        i_sigma, i_cross = self.names.index("sigma"), self.names.index("cross_level")
        x[i_sigma] = np.clip(
            2 * (model.sigma - self.sigma[0]) / (self.sigma[1] - self.sigma[0]) - 1, -1, 1
        )
        span = self.cross_level[1] - self.cross_level[0]
        x[i_cross] = (
            np.clip(2 * (model.cross_level - self.cross_level[0]) / span - 1, -1, 1)
            if span > 0
            else 0.0
        )
        return x


@dataclass(frozen=True)
class LeastFavourable:
    """Result of :func:`least_favourable`.

    Parameters
    ----------
    member : RecordModel
        The least-favourable healthy member found.
    x : ndarray
        Its position in the family's box (:attr:`HealthyFamily.names` order).
    moments : LlrMoments
        LLR moments of the faulty record against it.
    power : float
        NP power at size ``alpha`` against it: the bound.
    nominal_power : float
        NP power against the healthy member at the box centre (everything known).
    starts : int
        Optimiser starts (per track factor).
    evaluations : int
        Objective evaluations in all.
    """

    member: RecordModel
    x: np.ndarray
    moments: LlrMoments
    power: float
    nominal_power: float
    starts: int
    evaluations: int


def least_favourable(
    faulty: RecordModel,
    family: HealthyFamily,
    fs: float,
    duration: float,
    points: Sequence[str] = POINTS,
    alpha: float = 0.01,
    starts: int = 3,
    seed: int = 0,
    panel_hz: float = DEFAULT_PANEL_HZ,
    maxiter: int = 200,
    fixed: Mapping[str, float] | None = None,
    objective: str = "power",
    initial: Sequence[np.ndarray] = (),
) -> LeastFavourable:
    """The healthy member of ``family`` against which ``faulty`` is hardest to detect.

    Minimises the NP power at size ``alpha`` over the box with
    ``scipy.optimize.minimize(method="L-BFGS-B")`` (bounds ``[-1, 1]``, gradients
    by finite differences), once per track factor from the box centre and from
    ``starts - 1`` uniform random points.  The objective is ``Phi^-1`` of the
    saddlepoint power of :func:`np_power`: monotone in the power, and it does not
    saturate where the power is 1.  See the module docstring for why the minimum
    is an upper bound on any detector's power at that false-alarm rate.

    Parameters
    ----------
    faulty : RecordModel
        The faulty record's model (fixed).
    family : HealthyFamily
        The box the healthy member moves over.
    fs : float
        Sampling rate [Hz].
    duration : float
        Analysed record duration [s].
    points : sequence of str
        Reference points used.
    alpha : float
        False-alarm probability.
    starts : int
        Starts per track factor: the centre, then ``starts - 1`` random points.
    seed : int
        Seed of the random starts.
    panel_hz : float
        Quadrature panel width [Hz].
    maxiter : int
        L-BFGS-B iteration limit per start.
    fixed : mapping of str to float, optional
        Coordinates of ``x`` (:attr:`HealthyFamily.names`) held at the given
        value in [-1, 1] instead of optimised, e.g. ``{"speed": 0.0}``: a true
        speed off the faulty record's moves the track band's upper edge
        ``V / 3 m``, and the sliver where one record has track and the other
        only noise separates them on its own, so the minimum sits at equal
        speeds, on a kink L-BFGS-B's finite differences do not handle well.
    objective : {"power", "j"}
        ``"power"``: ``Phi^-1`` of the saddlepoint NP power (the bound itself).
        ``"j"``: the J-divergence ``KL(0||1) + KL(1||0)`` per second, a cheaper
        proxy whose minimiser does not depend on the duration (every moment
        scales with T); the result's ``power`` is still the NP power at that member.
    initial : sequence of ndarray
        More starting points (full ``x``, held coordinates overwritten), e.g. the
        optimum of a neighbouring case; tried first, for every track factor.

    Returns
    -------
    LeastFavourable
    """
    from scipy.optimize import minimize

    if starts < 1:
        raise ParameterError(f"starts must be >= 1, got {starts!r}")
    points = tuple(points)
    rng = np.random.default_rng(seed)
    cache = _Cache()
    count = 0
    centre = family.centre(faulty)

    fixed = dict(fixed or {})
    unknown = sorted(set(fixed) - set(family.names))
    if unknown:
        raise ParameterError(f"unknown coordinate(s) {unknown}; the family has {family.names}")
    held = np.array([n in fixed for n in family.names])
    centre[held] = [fixed[n] for n in family.names if n in fixed]

    def full(y: np.ndarray) -> np.ndarray:
        x = centre.copy()
        x[~held] = y
        return x

    def moments(x: np.ndarray, factor: float) -> LlrMoments:
        nonlocal count
        count += 1
        member = family.member(x, factor, faulty.speed_kmh)
        return _llr_moments(member, faulty, fs, duration, points, panel_hz, cache)

    nominal_factor = faulty.params.track_factor
    nominal = moments(
        centre,
        nominal_factor if nominal_factor in family.track_factors else family.track_factors[0],
    )
    if objective not in ("power", "j"):
        raise ParameterError(f"unknown objective {objective!r}; choose 'power' or 'j'")

    def score(x: np.ndarray, factor: float) -> float:
        m = moments(x, factor)
        if objective == "j":
            return m.j_divergence / m.duration
        return _saddlepoint_probit(m, alpha)

    best = None
    n_free = int((~held).sum())
    warm = [np.asarray(x, dtype=float)[~held] for x in initial]
    for factor in family.track_factors:
        firsts = [*warm, centre[~held]]
        for k in range(len(firsts) + starts - 1):
            y0 = firsts[k] if k < len(firsts) else rng.uniform(-1, 1, n_free)
            res = minimize(
                lambda y, f=factor: score(full(y), f),
                y0,
                method="L-BFGS-B",
                bounds=[(-1.0, 1.0)] * n_free,
                options={"maxiter": maxiter},
            )
            if best is None or res.fun < best[0]:
                best = (float(res.fun), full(np.clip(res.x, -1, 1)), factor)
    _, x, factor = best
    m = moments(x, factor)
    return LeastFavourable(
        member=family.member(x, factor, faulty.speed_kmh),
        x=x,
        moments=m,
        power=np_power(m, alpha),
        nominal_power=np_power(nominal, alpha),
        starts=starts,
        evaluations=count,
    )


def least_favourable_pair(
    damper: str,
    level: float,
    speed_kmh: float,
    family: HealthyFamily,
    fs: float,
    duration: float,
    points: Sequence[str] = POINTS,
    alpha: float = 0.01,
    seed: int = 0,
    starts: int = 1,
    panel_hz: float = DEFAULT_PANEL_HZ,
    maxiter: int = 100,
) -> tuple[LeastFavourable, RecordModel]:
    """The hardest faulty record of the family against its least-favourable healthy member.

    Both the healthy and the faulty bogie move over the box (the faulty one with
    ``damper`` at ``level`` of its own ``c_b``, :meth:`HealthyFamily.faulty_member`);
    their true speeds are both the logged one (see :func:`least_favourable`,
    ``fixed``).  Minimises the J-divergence rate jointly with L-BFGS-B over every
    pair of track factors, from the centre and ``starts - 1`` random points.  The
    power found bounds the right-damper rate on the *worst* faulty record of the
    family, not the family's average.

    Parameters
    ----------
    damper : str
        Failed corner.
    level : float
        Its remaining damping fraction.
    speed_kmh : float
        Speed [km/h].
    family : HealthyFamily
        The box both bogies move over.
    fs : float
        Sampling rate [Hz].
    duration : float
        Analysed record duration [s].
    points : sequence of str
        Reference points used.
    alpha : float
        False-alarm probability.
    seed : int
        Seed of the random starts.
    starts : int
        Starts per pair of track factors.
    panel_hz : float
        Quadrature panel width [Hz].
    maxiter : int
        L-BFGS-B iteration limit per start.

    Returns
    -------
    (LeastFavourable, RecordModel)
        The result for the healthy member (``nominal_power``: the two box
        centres), and the faulty record found.
    """
    from scipy.optimize import minimize

    points = tuple(points)
    names = family.names
    d = len(names)
    # The healthy bogie keeps every coordinate but the speed; the faulty one also loses
    # its failed corner's tolerance (that corner is at ``level`` exactly).
    free_h = np.array([n != "speed" for n in names])
    free_f = free_h & np.array([n != f"damping_{damper}" for n in names])
    k = int(free_h.sum())
    rng = np.random.default_rng(seed)
    count = 0

    def models(y: np.ndarray, fh: float, ff: float) -> tuple[RecordModel, RecordModel]:
        xh, xf = np.zeros(d), np.zeros(d)
        xh[free_h], xf[free_f] = y[:k], y[k:]
        return (
            family.member(xh, fh, speed_kmh),
            family.faulty_member(xf, ff, speed_kmh, damper, level),
        )

    def j_rate(y: np.ndarray, fh: float, ff: float) -> float:
        nonlocal count
        count += 1
        h, f = models(y, fh, ff)
        return _llr_moments(h, f, fs, duration, points, panel_hz, None).j_divergence / duration

    best = None
    n_free = k + int(free_f.sum())
    for fh in family.track_factors:
        for ff in family.track_factors:
            for s in range(starts):
                y0 = np.zeros(n_free) if s == 0 else rng.uniform(-1, 1, n_free)
                res = minimize(
                    j_rate,
                    y0,
                    args=(fh, ff),
                    method="L-BFGS-B",
                    bounds=[(-1.0, 1.0)] * n_free,
                    options={"maxiter": maxiter},
                )
                if best is None or res.fun < best[0]:
                    best = (float(res.fun), np.clip(res.x, -1, 1), fh, ff)
    _, y, fh, ff = best
    h, f = models(y, fh, ff)
    m = _llr_moments(h, f, fs, duration, points, panel_hz, None)
    centre_h, centre_f = models(
        np.zeros(n_free), family.track_factors[-1], family.track_factors[-1]
    )
    nominal = _llr_moments(centre_h, centre_f, fs, duration, points, panel_hz, None)
    xh = np.zeros(d)
    xh[free_h] = y[:k]
    result = LeastFavourable(
        member=h,
        x=xh,
        moments=m,
        power=np_power(m, alpha),
        nominal_power=np_power(nominal, alpha),
        starts=starts,
        evaluations=count,
    )
    return result, f


def faulty_model(damper: str, level: float, speed_kmh: float, **changes) -> RecordModel:
    """Nominal faulty record: Table 1 bogie, one damper at ``level`` of c_b.

    Parameters
    ----------
    damper : str
        Corner ``"11"``, ``"12"``, ``"21"`` or ``"22"``.
    level : float
        Remaining damping fraction of that corner.
    speed_kmh : float
        Speed [km/h] (exact).
    **changes
        Other :class:`RecordModel` fields (sigma, cross_level, noise...).
    """
    if damper not in CORNERS:
        raise ParameterError(f"damper must be one of {list(CORNERS)}, got {damper!r}")
    return replace(RecordModel(damper=DamperState({damper: level}), speed_kmh=speed_kmh), **changes)
