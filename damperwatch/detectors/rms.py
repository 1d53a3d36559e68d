"""RMS at two frame points against model references: the paper's proposed method.

The paper (section 4) proposes to detect a failed damper from the RMS
acceleration at two frame reference points, compared with reference values
for the same speed.  This detector makes that work when the track quality is
unknown.

What scales and what does not
    The model is linear, so every mean square is a sum of the vertical level's
    and the cross-level's contributions, ``ms = s_v^2 V_h + s_c^2 X_h`` (plus
    sensor noise ``n^2 W``), where ``V_h`` and ``X_h`` are the unit-sigma mean
    squares under hypothesis ``h``.  An unknown ``s_v`` multiplies both points
    alike, so the broadband RMS at two points carries one sigma-free number, their
    ratio, and one number cannot tell four dampers and their severity apart.
    The detector therefore uses the RMS of each point in a few **wavelength
    bands** (3-4 m, ..., 20-120 m by default: the same track wavelengths at every
    speed).  The long-wavelength bands, where the frame follows the track
    whatever its damping, pin the track intensity down; the short ones, around
    the frame modes, carry the damper signature.  For each hypothesis the
    intensities ``(s_v^2, s_c^2, n^2) >= 0`` are fitted to the record (non-negative
    least squares in relative terms, cross-level at most ``max_cross_level``
    times the level), so the verdict is invariant to the track's sigma.

References
    Closed form (the frequency response through
    :func:`~damperwatch.simulators.track_response`, summed over the ORE B176
    spectrum in each band, as :func:`~damperwatch.simulators.expected_rms` does
    for the whole band) for the nominal bogie and each damper at each level of
    ``levels``.  Built lazily on a speed grid (``speed_step``) and interpolated
    in log between nodes.  No training data is needed; ``fit(healthy_records)``
    also learns a per-band correction of the healthy reference, the scatter and
    the decision margin.

Noise model (log mean squares, covariance ``Sigma`` per hypothesis)
    * finite record length: for a Gaussian track, ``Cov(ms_p, ms_q) = (1/T) int
      |G_pq(f)|^2 df`` over the band, from the model's cross-spectra (the paper's
      fixed-amplitude synthesis scatters less: conservative there);
    * uncertain parts: ``J C J'`` with ``J`` the sensitivities of the log mean
      squares, uniform on +/-``tolerance`` for each corner's damping and
      stiffness and on +/-``mismatch`` for the bogie's c_b, k_b and
      ``MISMATCH_PARAMETERS`` (a test bogie is not the model's);
    * ``model_error``: an independent relative error floor per band.
    The log-likelihood ``-chi^2 / 2 - log det Sigma / 2`` of each hypothesis gives
    a posterior (``prior_none`` on "none", shifted by a log-odds ``margin``
    calibrated for a false-alarm rate); the severity is the posterior mean of
    the failed damper's level.

What two points cannot do
    A damper and its diagonal opposite (11 and 22, 12 and 21) raise the same two
    corners; they differ only through the trailing wheelset's delay (the front of
    the bogie is excited first), so these pairs are the hard ones and the margin
    shrinks at some speeds.  ``analysis/choose_points.py`` measures, for every
    pair of points, how far apart the hypotheses stay after the track
    intensities are fitted out; ``docs/detectors.md`` gives the numbers.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from damperwatch.detectors.base import check_records
from damperwatch.detectors.hypotheses import (
    Hypothesis,
    class_posterior,
    hypothesis_grid,
    severity,
)
from damperwatch.detectors.model_based import Evidence, ModelBasedDetector, check_positive
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators import (
    CORNERS,
    POINTS,
    BogieParameters,
    DamperState,
    TrackSettings,
    track_response,
)
from damperwatch.simulators.simulate import kmh_to_ms

__all__ = [
    "DEFAULT_BAND_EDGES",
    "DEFAULT_POINTS",
    "MISMATCH_PARAMETERS",
    "RMSDetector",
    "ReferenceTable",
    "band_mean_squares",
    "reference_table",
]

#: Default points (see ``analysis/choose_points.py`` and ``docs/detectors.md``).
DEFAULT_POINTS = ("B11", "B12")
#: Default band edges as track wavelengths [m], shortest first.
DEFAULT_BAND_EDGES = (3.0, 4.0, 5.0, 6.5, 8.5, 12.0, 20.0, 120.0)
#: Bogie parameters whose uncertainty (``mismatch``) enters the noise model, besides the
#: per-corner damping and stiffness (whose sums are c_b and k_b).
MISMATCH_PARAMETERS = ("m_b", "J_btheta", "J_bphi", "m_w", "k_r", "c_r", "k_H")
#: Reference sigma of the unit tables [m].
_SIGMA_REF = 1e-3
#: Spectral components of the reference integration over 3-120 m.
_N_COMPONENTS = 1500


def _band_masks(wavenumbers: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(n_bands, n_components): component in the band [lambda_i, lambda_{i+1})."""
    lam = 2 * math.pi / wavenumbers
    return np.stack([(lam >= lo) & (lam < hi) for lo, hi in itertools.pairwise(edges)])


@dataclass(frozen=True, eq=False)
class ReferenceTable:
    """Unit-sigma band mean squares of every hypothesis at one speed.

    Attributes
    ----------
    vertical : ndarray, shape (n_hyp, n_features)
        Mean square per (point, band) for a vertical level of sigma 1 mm
        [(m/s^2)^2]; features ordered point-major.
    cross : ndarray, shape (n_hyp, n_features)
        Same for a cross-level of sigma 1 mm.
    finite : ndarray, shape (n_hyp, 3, n_features, n_features)
        ``int |G_pq|^2 df`` per band [(m/s^2)^4 / Hz], split as the coefficients of
        ``a_v^2``, ``a_c^2`` and ``a_v a_c`` (``a`` the intensities relative to
        1 mm): times ``1/T`` the covariance of the mean squares of a record of
        duration T (block diagonal by band).  The cross-level term matters: for
        a healthy bogie, B11 and B12 differ by the record's chance correlation
        between bounce-pitch (from the level) and roll (from the cross-level).
    jacobian : ndarray, shape (n_features, 8 + len(MISMATCH_PARAMETERS))
        d log(ms) / d(fraction) of each corner's damping then stiffness, then of
        each of ``MISMATCH_PARAMETERS`` (relative change), nominal bogie.
    """

    vertical: np.ndarray
    cross: np.ndarray
    finite: np.ndarray
    jacobian: np.ndarray


def _responses(params, damper, speed, wavenumbers, rows):
    v, c = track_response(wavenumbers, speed, params, damper)
    return v[:, rows], c[:, rows]


@lru_cache(maxsize=256)
def reference_table(params: BogieParameters, speed_kmh: float, points: tuple[str, ...],
                    band_edges: tuple[float, ...], hypotheses: tuple[Hypothesis, ...]
                    ) -> ReferenceTable:
    """Closed-form band mean squares of each hypothesis at one speed (cached).

    Parameters
    ----------
    params : BogieParameters
    speed_kmh : float
        [km/h].
    points : tuple of str
    band_edges : tuple of float
        Wavelength band edges [m], increasing.
    hypotheses : tuple of Hypothesis

    Returns
    -------
    ReferenceTable
    """
    speed = kmh_to_ms(speed_kmh)
    edges = np.asarray(band_edges, dtype=float)
    track = TrackSettings(sigma=_SIGMA_REF, cross_level_sigma=_SIGMA_REF,
                          n_components=_N_COMPONENTS, wavelength_min=float(edges[0]),
                          wavelength_max=float(edges[-1]))
    w = track.wavenumbers
    u2, c2 = track.amplitudes**2, track.cross_level_amplitudes**2
    masks = _band_masks(w, edges).astype(float)  # (nb, nc)
    df = speed * (w[1] - w[0]) / (2 * math.pi)  # component spacing [Hz]
    rows = [POINTS.index(p) for p in points]
    n_p, n_b = len(rows), masks.shape[0]

    def features(damper, bogie=params):
        hv, hc = _responses(bogie, damper, speed, w, rows)
        ms_v = 0.5 * (masks @ (np.abs(hv) ** 2 * u2[:, None])).T.ravel()
        ms_c = 0.5 * (masks @ (np.abs(hc) ** 2 * c2[:, None])).T.ravel()
        return (hv, hc), ms_v, ms_c

    def block(per_band):
        out = np.zeros((n_p * n_b, n_p * n_b))
        for b in range(n_b):
            idx = np.arange(n_p) * n_b + b
            out[np.ix_(idx, idx)] = per_band[b]
        return out

    vertical, cross, finite = [], [], []
    for h in hypotheses:
        (hv, hc), ms_v, ms_c = features(h.damper)
        vertical.append(ms_v)
        cross.append(ms_c)
        # Cross-spectral contribution of each component, c_pq = U^2/2 Hp conj(Hq).
        cv = 0.5 * u2[:, None, None] * hv[:, :, None] * np.conj(hv[:, None, :])
        cc = 0.5 * c2[:, None, None] * hc[:, :, None] * np.conj(hc[:, None, :])
        terms = (np.abs(cv) ** 2, np.abs(cc) ** 2, 2 * (cv * np.conj(cc)).real)
        finite.append([block(np.einsum("bc,cpq->bpq", masks, t) / df) for t in terms])
    base = np.log(features(DamperState())[1])
    step = 0.02
    jac = []
    for kind in ("damping", "stiffness"):
        for corner in CORNERS:
            change = {corner: 1 + step}
            d = (DamperState(change, allow_above_one=True) if kind == "damping"
                 else DamperState(stiffness=change))
            jac.append((np.log(features(d)[1]) - base) / step)
    for name in MISMATCH_PARAMETERS:
        changed = params.with_changes(**{name: getattr(params, name) * (1 + step)})
        jac.append((np.log(features(DamperState(), changed)[1]) - base) / step)
    return ReferenceTable(np.array(vertical), np.array(cross), np.array(finite),
                          np.array(jac).T)


def band_mean_squares(record: Record, points: Sequence[str], band_edges: Sequence[float]
                      ) -> tuple[np.ndarray, float]:
    """Mean square acceleration per point and wavelength band after the lead-in.

    From the periodogram of the analysed part (mean removed): the bins with
    ``V / lambda_hi <= f < V / lambda_lo`` of each band.

    Parameters
    ----------
    record : Record
    points : sequence of str
    band_edges : sequence of float
        Wavelength edges [m], increasing.

    Returns
    -------
    ms : ndarray, shape (len(points) * n_bands,)
        [(m/s^2)^2], point-major.
    duration : float
        Analysed duration T [s].
    """
    x = record.select(tuple(points)).analysed()
    n = x.shape[1]
    if n < 16:
        raise InputDataError(
            f"record has only {n} samples after its lead-in; it needs a longer run to be scored"
        )
    x = x - x.mean(axis=1, keepdims=True)
    spec = np.abs(np.fft.rfft(x, axis=1)) ** 2 * (2.0 / n**2)
    spec[:, 0] *= 0.5
    if n % 2 == 0:
        spec[:, -1] *= 0.5
    f = np.fft.rfftfreq(n, 1.0 / record.fs)
    v = kmh_to_ms(record.speed_kmh)
    edges = np.asarray(band_edges, dtype=float)
    if v / edges[0] >= record.fs / 2:
        raise InputDataError(
            f"sampling rate {record.fs:g} Hz does not resolve the {edges[0]:g} m wavelength at "
            f"{record.speed_kmh:g} km/h; record at >= {math.ceil(2 * v / edges[0]) + 1} Hz"
        )
    lam_f = np.divide(v, f, out=np.full_like(f, np.inf), where=f > 0)
    masks = np.stack([(lam_f >= lo) & (lam_f < hi) for lo, hi in itertools.pairwise(edges)])
    return (spec @ masks.T.astype(float)).ravel(), n / record.fs


class RMSDetector(ModelBasedDetector):
    """Failed damper from band RMS at two frame points against closed-form references.

    Parameters
    ----------
    points : tuple of str
        The two (or more) frame points used, names from ``POINTS``.  Default
        ("B11", "B12"), both sides above the leading wheelset: the pair that
        separates the four dampers best (``analysis/choose_points.py``).
    levels : sequence of float
        Remaining damping fractions of the failure hypotheses, in [0, 1).
    params : BogieParameters, optional
        The detector's bogie model (Table 1 by default).
    band_edges : sequence of float
        Wavelength band edges [m], increasing; one band gives the plain RMS.
    tolerance : float
        Half-width of the uniform manufacturing tolerance of every healthy
        spring and damper (fraction), in the noise model.
    mismatch : float
        Half-width of the uniform uncertainty of the model's bogie parameters
        (c_b, k_b and ``MISMATCH_PARAMETERS``: masses, inertias, track), as a
        fraction, in the noise model: the test bogie is not the model's.
    model_error : float
        Relative error floor of every band mean square (model and speed error).
    record_scatter : float
        Factor on the Gaussian finite-record variance.  2 by default: a 2 km
        record of the simulator's Gaussian synthesis (300 components over 3-120 m,
        spacing ``2 pi / 920 m``) holds about half the independent spectral
        components of a continuous process over the same run (``L dW / 2 pi`` =
        2.2), and a real line is not stationary either.
    cross_level_ratio : float
        Cross-level sigma, as a multiple of the vertical sigma, assumed at least
        in the scatter model (0.5: a 0.7 mm cross-level on a 1.4 mm line).
    max_cross_level : float
        Largest cross-level sigma, as a multiple of the vertical sigma, the fit
        may use (cross-level makes a healthy bogie roll; unbounded, it could
        explain away a damper's roll).
    speed_step : float
        Spacing of the reference speed grid [km/h]; references are interpolated
        between nodes.
    prior_none : float
        Prior probability of a healthy bogie; the rest is shared by the four
        dampers.  0.5 by default: the band RMS likelihood is broad, and with a
        uniform prior over the five classes an uninformative record would get a
        fault score of 0.8.
    margin : float
        Log-odds added to "none" (on top of the prior) without training
        records: the evidence a failed damper needs beyond the model's
        likelihood ratio, for the model is never exact.  The default is the
        99 % point of the fault log-odds of 200 healthy hard-condition records
        of ``analysis/hard_conditions.py`` (seed 1, not the evaluation seed).
    false_alarm_rate : float
        Target false-alarm rate of ``fit(healthy_records)``: the learned margin
        is that quantile of the healthy records' fault log-odds.
    calibrate : {"references", "margin"}
        What ``fit(healthy_records)`` learns: the references' per-band
        correction and the scatter scale, then the margin (default); or the
        margin only (healthy records of a line whose references should stay the
        model's).
    threshold : float
        Fault score ``1 - P(none)`` above which a damper is declared failed.

    Attributes
    ----------
    points_ : tuple of str
    band_edges_ : ndarray, shape (n_bands + 1,)
    hypothesis_labels_, hypothesis_corners_ : ndarray of str, shape (n_hypotheses,)
    hypothesis_levels_ : ndarray, shape (n_hypotheses,)
    log_correction_ : ndarray, shape (n_features,)
        Learned log correction of every reference (0 without training records).
    scatter_scale_ : float
        Learned factor on the noise covariance (1 without training records).
    margin_ : float
        Log-odds added to "none": learned from healthy records, else ``margin``.
    n_training_records_ : int
    """

    name = "rms"
    #: Types a saved model holds beyond skops' safe set (collected by persistence.py).
    trusted_types: tuple[str, ...] = ("damperwatch.simulators.parameters.BogieParameters",)
    _scratch = ("_logdet",)
    _max_fraction = 0.5

    def __init__(self, points: Sequence[str] = DEFAULT_POINTS,
                 levels: Sequence[float] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8),
                 params: BogieParameters | None = None,
                 band_edges: Sequence[float] = DEFAULT_BAND_EDGES, tolerance: float = 0.05,
                 mismatch: float = 0.05, model_error: float = 0.02, record_scatter: float = 2.0,
                 cross_level_ratio: float = 0.5, max_cross_level: float = 1.0,
                 speed_step: float = 2.0, prior_none: float = 0.5, margin: float = 0.72,
                 false_alarm_rate: float = 0.01, calibrate: str = "references",
                 threshold: float = 0.5) -> None:
        self.points = points
        self.levels = levels
        self.params = params
        self.band_edges = band_edges
        self.tolerance = tolerance
        self.mismatch = mismatch
        self.model_error = model_error
        self.record_scatter = record_scatter
        self.cross_level_ratio = cross_level_ratio
        self.max_cross_level = max_cross_level
        self.speed_step = speed_step
        self.prior_none = prior_none
        self.margin = margin
        self.false_alarm_rate = false_alarm_rate
        self.calibrate = calibrate
        self.threshold = threshold

    # fitting ---------------------------------------------------------------------------

    def _validate(self) -> None:
        self._validate_common()
        try:
            edges = np.asarray(self.band_edges, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"band_edges must be wavelengths in m, got {self.band_edges!r}"
                                 ) from None
        if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0) or edges[0] <= 0:
            raise ParameterError(f"band_edges must be increasing wavelengths > 0 m, "
                                 f"got {self.band_edges!r}")
        check_positive("model_error", self.model_error, "", allow_zero=True)
        check_positive("record_scatter", self.record_scatter, "")
        check_positive("cross_level_ratio", self.cross_level_ratio, "", allow_zero=True)
        check_positive("max_cross_level", self.max_cross_level, "", allow_zero=True)
        check_positive("speed_step", self.speed_step, "km/h")
        if not 0.0 < self.prior_none < 1.0:
            raise ParameterError(f"prior_none must be in (0, 1), got {self.prior_none!r}")
        if self.calibrate not in ("references", "margin"):
            raise ParameterError(f"calibrate must be 'references' or 'margin', "
                                 f"got {self.calibrate!r}")
        hypothesis_grid(self.levels)

    def fit(self, records: Sequence[Record] | None = None,
            y: Sequence[str] | None = None) -> RMSDetector:
        """Set up the references; optionally calibrate on healthy records.

        With healthy records (at least 3; about ``1 / false_alarm_rate`` or more
        for the rate to mean something) the detector learns, with
        ``calibrate="references"``, a per-band log correction of the references
        and a scale of the noise covariance, then in any case the margin: the
        ``1 - false_alarm_rate`` quantile of those records' fault log-odds.

        Parameters
        ----------
        records : sequence of Record, optional
            Healthy records (or labelled records with ``y``; only those labelled
            "none" are used).  None or empty: model references, ``margin``.
        y : sequence of str, optional
            Labels of ``records``.

        Returns
        -------
        self
        """
        self._validate()
        self._set_hypotheses()
        self.band_edges_ = np.asarray(self.band_edges, dtype=float)
        n_feat = len(self.points_) * (self.band_edges_.size - 1)
        self.log_correction_ = np.zeros(n_feat)
        self.scatter_scale_ = 1.0
        self.margin_ = float(self.margin)
        self.n_training_records_ = 0
        if records is None or len(records) == 0:
            return self
        records = self._healthy_records(records, y)
        if len(records) < 3:
            raise InputDataError(
                f"calibrating the healthy reference needs at least 3 healthy records, got "
                f"{len(records)}; call fit() without records to use the model references"
            )
        if self.calibrate == "references":
            residuals = [self._fit_hypotheses(*band_mean_squares(r, self.points_,
                                                                 self.band_edges_),
                                              r.speed_kmh, only_nominal=True)[0][0]
                         for r in records]
            self.log_correction_ = np.mean(residuals, axis=0)
            # Scatter left once the correction is applied, per degree of freedom.
            dof = max(n_feat - 3, 1)
            chi2_after = [self._fit_hypotheses(*band_mean_squares(r, self.points_,
                                                                  self.band_edges_),
                                               r.speed_kmh, only_nominal=True)[1][0]
                          for r in records]
            self.scatter_scale_ = float(max(np.median(chi2_after) / dof, 0.25))
        # Margin: the healthy records' fault log-odds at the target rate.
        self.margin_ = 0.0
        self.margin_ = self._margin_quantile(self._fault_log_odds(self.log_likelihood(records)))
        self.n_training_records_ = len(records)
        return self

    # references ------------------------------------------------------------------------

    def references(self, speed_kmh: float) -> ReferenceTable:
        """Reference table at a speed [km/h], interpolated between grid nodes."""
        step = float(self.speed_step)
        lo = math.floor(speed_kmh / step) * step
        frac = (speed_kmh - lo) / step
        p = self._bogie()
        key = (p, self.points_, tuple(float(e) for e in self.band_edges_), self._hypotheses())
        a = reference_table(p, max(lo, step), *key[1:])
        if frac < 1e-9:
            return a
        b = reference_table(p, lo + step, *key[1:])

        def mix(x, y, log=False):
            return np.exp((1 - frac) * np.log(x) + frac * np.log(y)) if log else (
                (1 - frac) * x + frac * y)

        return ReferenceTable(mix(a.vertical, b.vertical, True), mix(a.cross, b.cross, True),
                              mix(a.finite, b.finite), mix(a.jacobian, b.jacobian))

    def _parameter_covariance(self, jacobian: np.ndarray) -> np.ndarray:
        """Covariance of the log band mean squares from uncertain bogie parameters.

        Uniform on [-t, t] (variance t^2 / 3) for each corner's damping and
        stiffness (``tolerance``), and on [-m, m] for each bogie parameter
        (``mismatch``): c_b and k_b move all four corners together, the others
        (``MISMATCH_PARAMETERS``) have their own columns.
        """
        corners = jacobian[:, :8]
        var_t, var_m = self.tolerance**2 / 3.0, self.mismatch**2 / 3.0
        together = np.column_stack([corners[:, :4].sum(axis=1), corners[:, 4:].sum(axis=1)])
        return (var_t * corners @ corners.T + var_m * together @ together.T
                + var_m * jacobian[:, 8:] @ jacobian[:, 8:].T)

    # scoring ---------------------------------------------------------------------------

    def _fit_hypotheses(self, ms: np.ndarray, duration: float, speed_kmh: float,
                        only_nominal: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Log residuals (n_hyp, n_feat) and chi^2 (n_hyp,) after fitting the intensities.

        Also stores the log-determinant per hypothesis in ``self._logdet`` (scratch).
        """
        if np.any(ms <= 0):
            raise InputDataError("a band of the record has no energy (constant signal?)")
        ref = self.references(speed_kmh)
        corr = np.exp(self.log_correction_)
        n_feat = ms.size
        sig_tol = self._parameter_covariance(ref.jacobian)
        # Sensor noise: white over [0, fs/2]; the band width relative to that is unknown
        # here (fs is per record), so use the band width in Hz per unit noise density.
        v = kmh_to_ms(speed_kmh)
        edges = self.band_edges_
        width = np.tile(v / edges[:-1] - v / edges[1:], len(self.points_))
        r2 = self.max_cross_level**2
        n_hyp = 1 if only_nominal else ref.vertical.shape[0]
        resid = np.empty((n_hyp, n_feat))
        chi2 = np.empty(n_hyp)
        logdet = np.empty(n_hyp)
        floor = sig_tol + self.model_error**2 * np.eye(n_feat)
        # All hypotheses at once (stacked linear algebra): the same Gauss-Newton steps
        # as one hypothesis at a time, without a Python loop over them.
        V = ref.vertical[:n_hyp] * corr  # (H, F)
        X = ref.cross[:n_hyp] * corr
        # Columns: level, cross-level (bounded by r2 x level), sensor noise.
        design = np.stack([V, X + V / r2 if r2 > 0 else V, np.broadcast_to(width, V.shape)],
                          axis=-1)  # (H, F, 3)
        fvv, fcc, fvc = (ref.finite[:n_hyp, k] for k in range(3))  # (H, F, F) each
        log_ms = np.log(ms)
        scale0 = np.exp(np.mean(log_ms - np.log(V), axis=1))  # (H,)
        start = np.zeros((n_hyp, 3))
        start[:, 0] = scale0
        theta = start.copy()
        active = np.ones(n_hyp, dtype=bool)  # hypotheses still iterating
        L = np.empty((n_hyp, n_feat, n_feat))
        for _ in range(4):
            # Gauss-Newton on log residuals, each step a non-negative least squares
            # around the current model mu: log(D theta) ~ log(mu) + D (theta - theta_k) / mu.
            h = np.flatnonzero(active)
            if not h.size:
                break
            th = theta[h]
            a_v = np.maximum(th[:, 0] + (th[:, 1] / r2 if r2 > 0 else th[:, 1]),
                             1e-3 * scale0[h])
            # The cross-level's share of the mean squares is small and poorly fitted,
            # but its chance correlation with the level sets how far B11 and B12 of a
            # healthy bogie differ: at least the nominal ratio enters the scatter.
            a_c = np.maximum(th[:, 1] if r2 > 0 else 0.0, self.cross_level_ratio**2 * a_v)
            mu = np.einsum("hfk,hk->hf", design[h], th)
            fin = ((a_v**2)[:, None, None] * fvv[h] + (a_c**2)[:, None, None] * fcc[h]
                   + (a_v * a_c)[:, None, None] * fvc[h]) * corr[:, None] * corr
            signal = a_v[:, None] * V[h] + a_c[:, None] * X[h]
            rel_fin = self.record_scatter * fin / (duration * signal[:, :, None]
                                                   * signal[:, None, :])
            L[h] = np.linalg.cholesky((rel_fin + floor) * self.scatter_scale_)
            A = np.linalg.solve(L[h], design[h] / mu[:, :, None])
            b = np.linalg.solve(L[h], (log_ms - np.log(mu) + 1.0)[:, :, None])[:, :, 0]
            new = _nnls3(A, b)
            dead = ~np.any(new > 0, axis=1)
            new[dead] = start[h[dead]]
            theta[h] = new
            active[h[dead]] = False
        resid = log_ms - np.log(np.maximum(np.einsum("hfk,hk->hf", design, theta), 1e-300))
        w = np.linalg.solve(L, resid[:, :, None])[:, :, 0]
        chi2 = np.einsum("hf,hf->h", w, w)
        logdet = 2 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1)
        self._logdet = logdet
        return resid, chi2

    def log_likelihood(self, records: Sequence[Record]) -> np.ndarray:
        """Log-likelihood of each hypothesis for each record.

        Returns
        -------
        ndarray, shape (n_records, n_hypotheses)
        """
        from sklearn.utils.validation import check_is_fitted
        from threadpoolctl import threadpool_limits

        check_is_fitted(self)
        records = check_records(records, self.points_)
        out = []
        # Small matrices: threaded BLAS only adds overhead.
        with threadpool_limits(limits=1, user_api="blas"):
            for rec in records:
                ms, duration = band_mean_squares(rec, self.points_, self.band_edges_)
                _, chi2 = self._fit_hypotheses(ms, duration, rec.speed_kmh)
                out.append(-0.5 * chi2 - 0.5 * self._logdet)
        return np.array(out)

    def _prior_none(self) -> float:
        """``prior_none`` shifted by ``margin_`` in log-odds."""
        return float(1.0 / (1.0 + (1.0 - self.prior_none) / self.prior_none
                            * math.exp(-self.margin_)))

    def _fault_log_odds(self, ll: np.ndarray) -> np.ndarray:
        """``log P(failed) / P(none)`` per record at the current margin, shape (n_records,)."""
        from scipy.special import logsumexp

        labels = self.hypothesis_labels_
        healthy = labels == "none"
        p = self._prior_none()
        n_fault = int(np.sum(~healthy))
        # Uniform prior within each side: (1 - p) over the fault hypotheses, p over "none".
        return (logsumexp(ll[:, ~healthy], axis=1) + math.log((1 - p) / n_fault)
                - logsumexp(ll[:, healthy], axis=1) - math.log(p / int(healthy.sum())))

    def _evidence(self, records: list[Record]) -> Evidence:
        """Posterior over the hypotheses once: class scores and posterior-mean severity."""
        ll = self.log_likelihood(records)
        post, classes = class_posterior(ll, self._hypotheses(), self._prior_none())
        return Evidence(classes, lambda labels: severity(post, self._hypotheses(), labels), ll)


#: The non-empty column subsets of a 3-column least-squares problem.
_SUBSETS = [np.array(c) for c in ((0,), (1,), (2,), (0, 1), (0, 2), (1, 2), (0, 1, 2))]


def _nnls3(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Non-negative least squares ``min |A x - b|, x >= 0`` for a stack of 3-column problems.

    The optimum is the unconstrained least-squares solution on some subset of the
    columns, with positive coefficients; every such candidate is feasible, so the
    one of least residual (or 0) is the optimum.  Seven small solves per problem
    instead of an active-set loop each (``scipy.optimize.nnls``, which the tests
    compare with).  Subsets whose columns are (numerically) dependent are skipped:
    their optimum is also reached without one of the dependent columns.

    Parameters
    ----------
    A : ndarray, shape (n, m, 3)
    b : ndarray, shape (n, m)

    Returns
    -------
    ndarray, shape (n, 3)
    """
    n = A.shape[0]
    gram_all = np.einsum("nmi,nmj->nij", A, A)  # (n, 3, 3): every subset's normal equations
    rhs_all = np.einsum("nmi,nm->ni", A, b)
    best = np.zeros((n, 3))
    best_cost = np.zeros(n)  # |A x - b|^2 - |b|^2, 0 for x = 0
    for cols in _SUBSETS:
        gram = gram_all[:, cols[:, None], cols]
        rhs = rhs_all[:, cols]
        diag = np.einsum("nii->ni", gram)
        # det / product of the diagonal (1 for orthogonal columns, 0 for dependent ones)
        ok = np.all(diag > 0, axis=1)
        if cols.size > 1:
            ok &= np.linalg.det(gram) > 1e-12 * np.prod(diag, axis=1)
        if not ok.any():
            continue
        x = np.zeros((n, cols.size))
        x[ok] = np.linalg.solve(gram[ok], rhs[ok][:, :, None])[:, :, 0]
        cost = -np.einsum("ni,ni->n", x, rhs)  # at the subset's optimum x'Gx = x'c
        better = ok & np.all(x > 0, axis=1) & (cost < best_cost)
        if better.any():
            full = np.zeros((int(better.sum()), 3))
            full[:, cols] = x[better]
            best[better] = full
            best_cost[better] = cost[better]
    return best
