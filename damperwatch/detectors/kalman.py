"""Kalman-filter residual bank: which damper model explains the frame accelerations best.

One Kalman filter per hypothesis (healthy; each damper at several remaining
fractions) runs on the 22-state bogie model augmented with the track input of
:mod:`damperwatch.detectors.shaping` (vertical level and cross-level as
shaping filters of white noise, the trailing wheelset's delay as a Pade
all-pass).  Each filter whitens the measured frame accelerations if, and only
if, its model is the right one; the innovations' Gaussian log-likelihood,
accumulated after the record's lead-in, gives a posterior over the hypotheses
(uniform prior over the five classes).

Unknown track quality.  Process noise (the track intensity, set by ``sigma``)
and measurement noise are taken proportional to one unknown scale ``alpha``:
then the Kalman gain does not depend on ``alpha``, the innovations scale with
``sqrt(alpha)``, and ``alpha`` has the closed-form maximum-likelihood estimate
``mean(nu' S^-1 nu) / m`` per hypothesis.  The profiled log-likelihood

    LL = -N/2 (m log(2 pi alpha_hat) + log det S + m)

is the same whatever the track's sigma, so ``sigma`` only fixes the nominal
ratio of track to sensor noise.

Two paths compute the innovations:

``"steady-state"`` (default)
    The discrete algebraic Riccati equation is solved once per hypothesis
    (:func:`scipy.linalg.solve_discrete_are`), giving a constant gain ``K``.
    The predictor ``x[k+1] = F (I - K H) x[k] + F K y[k]`` is diagonalised and
    runs as one first-order :func:`scipy.signal.lfilter` per mode.
``"filterpy"``
    filterpy's ``KalmanFilter`` predict/update loop (the reference, slow),
    through :mod:`damperwatch.detectors.filterpy_adapter`.

Both agree once filterpy's covariance has converged to the Riccati solution
(the lead-in is longer than that).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.linalg
import scipy.signal

from damperwatch.detectors.base import LABELS, DamperDetector, check_records
from damperwatch.detectors.hypotheses import (
    Hypothesis,
    class_posterior,
    hypothesis_grid,
    interpolated_level,
)
from damperwatch.detectors.shaping import track_input_model
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators import POINTS, BogieParameters, DamperState, state_space
from damperwatch.simulators.simulate import kmh_to_ms

__all__ = ["METHODS", "FilterModel", "KalmanDetector", "SteadyStateFilter", "filter_model",
           "solve_riccati", "steady_state_filter"]

#: Ways of computing the innovations.
METHODS = ("steady-state", "filterpy")


@dataclass(frozen=True, eq=False)  # hashed by identity, so lru_cache can key on it
class FilterModel:
    """Discrete model of one hypothesis: ``x[k+1] = F x[k] + w``, ``y[k] = H x[k] + v``.

    States are the bogie's 22 followed by the track input's, each scaled by
    its stationary standard deviation (for a well-conditioned Riccati
    equation); innovations do not depend on that scaling.

    Attributes
    ----------
    F : ndarray, shape (n, n)
    H : ndarray, shape (m, n)
        Rows: the measured points [m/s^2].
    Q : ndarray, shape (n, n)
        Process noise covariance per step.
    R : ndarray, shape (m, m)
        Measurement noise covariance [(m/s^2)^2].
    dt : float
        Sampling interval [s].
    """

    F: np.ndarray
    H: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    dt: float


@lru_cache(maxsize=512)
def filter_model(params: BogieParameters, damper: DamperState, speed_kmh: float, fs: float,
                 points: tuple[str, ...], sigma: float, cross_level_sigma: float,
                 measurement_noise: float, pade_order: int,
                 wavelength_min: float | None = None, lowpass_order: int = 4) -> FilterModel:
    """Discretise the bogie plus track-input model of one hypothesis (cached).

    Parameters
    ----------
    params : BogieParameters
    damper : DamperState
    speed_kmh : float
        Running speed [km/h].
    fs : float
        Sampling rate [Hz]; the model is discretised exactly (matrix exponential)
        at ``dt = 1 / fs``, the process noise from the stationary covariance,
        ``Q = P - F P F'``.
    points : tuple of str
        Measured points, in ``POINTS`` names.
    sigma, cross_level_sigma : float
        Nominal vertical and cross-level sigma over 3-25 m [m].
    measurement_noise : float
        Standard deviation of the sensor noise at the nominal sigma [m/s^2].
    pade_order : int
        Order of the trailing wheelset's delay approximant.
    wavelength_min : float, optional
        Shortest track wavelength [m]: the track spectra are low-passed there
        (:func:`~damperwatch.detectors.shaping.track_input_model`).
    lowpass_order : int
        Order of that low-pass.

    Returns
    -------
    FilterModel
    """
    ss = state_space(params, damper)
    track = track_input_model(kmh_to_ms(speed_kmh), sigma, cross_level_sigma, 2 * params.a_b,
                              pade_order, wavelength_min, lowpass_order)
    nb, nt = ss.A.shape[0], track.A.shape[0]
    A = np.block([[ss.A, ss.B @ track.E], [np.zeros((nt, nb)), track.A]])
    G = np.vstack([np.zeros((nb, 2)), track.G])
    rows = [POINTS.index(p) for p in points]
    H = np.hstack([ss.C[rows], ss.D[rows] @ track.E])
    W = G @ track.Qc @ G.T
    P = scipy.linalg.solve_continuous_lyapunov(A, -W)
    P = 0.5 * (P + P.T)
    scale = np.sqrt(np.clip(np.diag(P), 0.0, None))
    scale[scale < 1e-12 * scale.max()] = 1.0  # unexcited states (no cross-level)
    dt = 1.0 / fs
    F = scipy.linalg.expm(A * dt)
    Q = P - F @ P @ F.T
    # Scaled coordinates x = T x~.
    Ti = 1.0 / scale
    F = Ti[:, None] * F * scale[None, :]
    Q = Ti[:, None] * Q * Ti[None, :]
    Q = 0.5 * (Q + Q.T)
    H = H * scale[None, :]
    R = measurement_noise**2 * np.eye(len(points))
    return FilterModel(F=F, H=H, Q=Q, R=R, dt=dt)


@dataclass(frozen=True)
class SteadyStateFilter:
    """Constant-gain Kalman filter in modal form.

    Attributes
    ----------
    model : FilterModel
    P : ndarray, shape (n, n)
        Steady-state prior covariance (Riccati solution).
    S : ndarray, shape (m, m)
        Innovation covariance ``H P H' + R``.
    K : ndarray, shape (n, m)
        Gain ``P H' S^-1`` (filterpy's update gain).
    mu : ndarray, shape (n_modes,), complex
        Eigenvalues of ``F (I - K H)``, one per conjugate pair.
    forcing : ndarray, shape (n_modes, m), complex
        ``V^-1 F K`` for those modes.
    output : ndarray, shape (m, n_modes), complex
        ``H V`` times 2 for complex modes (their conjugates are left out).
    """

    model: FilterModel
    P: np.ndarray
    S: np.ndarray
    K: np.ndarray
    mu: np.ndarray
    forcing: np.ndarray
    output: np.ndarray

    @property
    def logdet_S(self) -> float:
        """``log det S``."""
        return float(np.linalg.slogdet(self.S)[1])

    def innovations(self, y: np.ndarray) -> np.ndarray:
        """Innovations ``y[k] - H x_prior[k]`` from a zero initial state.

        Parameters
        ----------
        y : ndarray, shape (m, n_samples)
            Measured accelerations [m/s^2], channels first.

        Returns
        -------
        ndarray, shape (m, n_samples)
        """
        g = self.forcing @ y
        z = np.empty_like(g)
        for i, mu in enumerate(self.mu):
            # z[k] = sum_{j<k} mu^(k-1-j) g[j]: the prior estimate uses y up to k-1.
            z[i] = scipy.signal.lfilter([0.0, 1.0], [1.0, -mu], g[i])
        return y - (self.output.real @ z.real - self.output.imag @ z.imag)


def solve_riccati(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
                  tol: float = 1e-13, max_iter: int = 64) -> np.ndarray:
    """Steady-state prior covariance of the Kalman filter: the stabilising solution of

        P = F P F' - F P H' (H P H' + R)^-1 H P F' + Q,

    by the structured doubling algorithm (Chu, Fan, Lin 2005; quadratic
    convergence, each step a few n x n solves), falling back on
    :func:`scipy.linalg.solve_discrete_are` if it does not converge.  About 50
    times faster than that Schur method for these models, and it does not
    share its failure on ill-conditioned pencils (``ordqz`` "reordering
    failed", seen at 112 km/h with damper 21 at 0.7).

    Parameters
    ----------
    F : ndarray, shape (n, n)
    H : ndarray, shape (m, n)
    Q : ndarray, shape (n, n)
    R : ndarray, shape (m, m)

    Returns
    -------
    ndarray, shape (n, n)
    """
    A = F.T.copy()
    G = H.T @ np.linalg.solve(R, H)
    X = Q.copy()
    eye = np.eye(F.shape[0])
    for _ in range(max_iter):
        W = eye + G @ X
        WA, WG = np.linalg.solve(W, A), np.linalg.solve(W, G)
        X_new = X + A.T @ X @ WA
        G = G + A @ WG @ A.T
        A = A @ WA
        done = np.abs(X_new - X).max() <= tol * np.abs(X_new).max()
        X = X_new
        if done and np.all(np.isfinite(X)):
            return 0.5 * (X + X.T)
    X = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
    return 0.5 * (X + X.T)


@lru_cache(maxsize=512)
def steady_state_filter(model: FilterModel) -> SteadyStateFilter:
    """Solve the Riccati equation and diagonalise the closed-loop predictor.

    Raises
    ------
    ParameterError
        If the closed loop is too close to a defective matrix to diagonalise.
    """
    F, H, Q, R = model.F, model.H, model.Q, model.R
    P = solve_riccati(F, H, Q, R)
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T
    closed = F @ (np.eye(F.shape[0]) - K @ H)
    lam, V = np.linalg.eig(closed)
    if np.linalg.cond(V) > 1e10:
        raise ParameterError("the Kalman predictor's closed loop cannot be diagonalised; "
                             "change measurement_noise slightly")
    keep = lam.imag >= 0
    weight = np.where(lam.imag > 0, 2.0, 1.0)[keep]
    forcing = np.linalg.solve(V, F @ K)[keep]
    output = (H @ V)[:, keep] * weight
    return SteadyStateFilter(model=model, P=P, S=S, K=K, mu=lam[keep], forcing=forcing,
                             output=output)


def _positive(name: str, value: float, unit: str, allow_zero: bool = False) -> float:
    ok = isinstance(value, (int, float, np.floating)) and math.isfinite(value) and (
        value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ParameterError(f"{name} must be {'>=' if allow_zero else '>'} 0 {unit}, "
                             f"got {value!r}")
    return float(value)


class KalmanDetector(DamperDetector):
    """Bank of Kalman filters, one per damper hypothesis, scored by innovation likelihood.

    Parameters
    ----------
    points : tuple of str
        Measured frame points fed to the filters (names from ``POINTS``).
    levels : sequence of float
        Remaining damping fractions of the failed-damper hypotheses, in [0, 1).
    params : BogieParameters, optional
        The detector's model of the bogie (Table 1 by default).
    sigma : float
        Nominal vertical-level sigma over 3-25 m [m].  Only the ratio to
        ``measurement_noise`` matters: the overall scale is estimated per record.
    cross_level_sigma : float
        Nominal cross-level sigma over 3-25 m [m] (its own shaping filter, so a
        healthy bogie may roll).
    measurement_noise : float
        Sensor noise standard deviation at the nominal sigma [m/s^2].
    tolerance : float
        Manufacturing tolerance of a healthy damper (fraction of c_b): the
        class "none" also holds each damper at ``1 -/+ tolerance``, so a
        healthy bogie off nominal is not taken for a slightly failed one.  0
        keeps the nominal model alone.
    pade_order : int
        Order of the Pade approximant of the trailing wheelset's delay.
    max_fs : float
        The filters run on every ``step``-th sample, ``step = floor(fs / max_fs)``
        (at least 1) [Hz].  Subsampling is exact for this model (it is
        discretised at the subsampled interval, aliasing included) and loses
        little: the frame's track-driven response lies below V / 3 m (15 Hz at
        160 km/h).  100 Hz by default, five times fewer steps at 500 Hz.
    speed_resolution : float
        Models are built (and cached) at the speed rounded to this step [km/h].
    method : {"steady-state", "filterpy"}
        Fast constant-gain path, or filterpy's time-varying filter (reference).
    threshold : float
        Fault score ``1 - P(none)`` above which a damper is declared failed.

    Attributes
    ----------
    points_ : tuple of str
    hypothesis_labels_ : ndarray of str, shape (n_hypotheses,)
        Class of each hypothesis of the bank.
    hypothesis_corners_ : ndarray of str, shape (n_hypotheses,)
        The corner whose damping it varies ("" for the nominal bogie).
    hypothesis_levels_ : ndarray, shape (n_hypotheses,)
        That corner's damping fraction.
    """

    name = "kalman"

    def __init__(self, points: Sequence[str] = ("B11", "B12", "B21", "B22"),
                 levels: Sequence[float] = (0.0, 0.2, 0.4, 0.6, 0.8),
                 params: BogieParameters | None = None, sigma: float = 1.4e-3,
                 cross_level_sigma: float = 0.7e-3, measurement_noise: float = 0.02,
                 tolerance: float = 0.05, pade_order: int = 6, max_fs: float = 100.0,
                 speed_resolution: float = 1.0,
                 method: str = "steady-state", threshold: float = 0.5) -> None:
        self.points = points
        self.levels = levels
        self.params = params
        self.sigma = sigma
        self.cross_level_sigma = cross_level_sigma
        self.measurement_noise = measurement_noise
        self.tolerance = tolerance
        self.pade_order = pade_order
        self.max_fs = max_fs
        self.speed_resolution = speed_resolution
        self.method = method
        self.threshold = threshold

    def __getstate__(self) -> dict:
        """Pickled/persisted state without the scratch of the last scoring call."""
        state = super().__getstate__()
        for key in ("_memo",):
            state.pop(key, None)
        return state

    # fitting ---------------------------------------------------------------------------

    def _validate(self) -> None:
        pts = tuple(self.points)
        bad = [p for p in pts if p not in POINTS]
        if not pts or bad or len(set(pts)) != len(pts):
            raise ParameterError(f"points must be distinct names from {list(POINTS)}, "
                                 f"got {self.points!r}")
        if self.params is not None and not isinstance(self.params, BogieParameters):
            raise ParameterError("params must be a BogieParameters or None")
        _positive("sigma", self.sigma, "m")
        _positive("cross_level_sigma", self.cross_level_sigma, "m", allow_zero=True)
        _positive("measurement_noise", self.measurement_noise, "m/s^2")
        _positive("speed_resolution", self.speed_resolution, "km/h")
        _positive("max_fs", self.max_fs, "Hz")
        if self.method not in METHODS:
            raise ParameterError(f"unknown method {self.method!r}; choose one of {list(METHODS)}")
        if not 0.0 < self.threshold < 1.0:
            raise ParameterError(f"threshold must be in (0, 1), got {self.threshold!r}")
        hypothesis_grid(self.levels, self.tolerance)

    def fit(self, records: Sequence[Record] | None = None,
            y: Sequence[str] | None = None) -> KalmanDetector:
        """Validate the parameters and set up the hypothesis grid.

        The bank is model-based: no training data is needed, and records, if
        given, are only checked for the points this detector needs.

        Returns
        -------
        self
        """
        self._validate()
        if records is not None and len(records):
            check_records(records, tuple(self.points))
        hyps = hypothesis_grid(self.levels, self.tolerance)
        self.points_ = tuple(self.points)
        self.hypothesis_labels_ = np.array([h.label for h in hyps])
        self.hypothesis_corners_ = np.array([h.corner for h in hyps])
        self.hypothesis_levels_ = np.array([h.level for h in hyps])
        return self

    # scoring ---------------------------------------------------------------------------

    def _hypotheses(self) -> list[Hypothesis]:
        return [Hypothesis(str(lab), str(c), float(lev)) for lab, c, lev in
                zip(self.hypothesis_labels_, self.hypothesis_corners_, self.hypothesis_levels_)]

    def filter_models(self, speed_kmh: float, fs: float) -> list[FilterModel]:
        """The bank's discrete models at a speed [km/h] and sampling rate [Hz] (cached)."""
        from sklearn.utils.validation import check_is_fitted

        check_is_fitted(self)
        v = round(float(speed_kmh) / self.speed_resolution) * self.speed_resolution
        if v <= 0:
            raise InputDataError(f"speed {speed_kmh!r} km/h is not a running speed")
        p = self.params or BogieParameters()
        return [filter_model(p, h.damper, float(v), float(fs), self.points_, float(self.sigma),
                             float(self.cross_level_sigma), float(self.measurement_noise),
                             int(self.pade_order)) for h in self._hypotheses()]

    def _record_ll(self, rec: Record) -> np.ndarray:
        step = max(1, math.floor(rec.fs / self.max_fs + 1e-9))
        y = rec.select(self.points_).accelerations[:, ::step]
        fs = rec.fs / step
        start = math.ceil(rec.analysis_start * fs - 1e-9)
        if y.shape[1] - start < 10:
            raise InputDataError(
                f"record has {y.shape[1]} samples but its lead-in ends at sample {start}; "
                "it needs samples after the lead-in to be scored"
            )
        m = y.shape[0]
        out = []
        for model in self.filter_models(rec.speed_kmh, fs):
            if self.method == "steady-state":
                filt = steady_state_filter(model)
                nu = filt.innovations(y)[:, start:]
                quad = np.einsum("in,ij,jn->", nu, np.linalg.inv(filt.S), nu)
                logdet = filt.logdet_S * nu.shape[1]
            else:
                from damperwatch.detectors.filterpy_adapter import run_filterpy

                run = run_filterpy(model.F, model.H, model.Q, model.R, y.T)
                quad = run.mahalanobis_sq[start:].sum()
                # log det S_k from filterpy's per-step log-likelihood.
                logdet = float(np.sum(-2 * run.log_likelihood[start:] - run.mahalanobis_sq[start:]
                                      - m * math.log(2 * math.pi)))
            n = y.shape[1] - start
            alpha = quad / (n * m)  # profiled track/sensor intensity scale
            out.append(-0.5 * (n * m * math.log(2 * math.pi * alpha) + logdet + n * m))
        return np.array(out)

    def log_likelihood(self, records: Sequence[Record]) -> np.ndarray:
        """Profiled innovation log-likelihood of each hypothesis.

        Returns
        -------
        ndarray, shape (n_records, n_hypotheses)
            Hypotheses in the order of ``hypothesis_labels_`` / ``hypothesis_levels_``.
        """
        from sklearn.utils.validation import check_is_fitted
        from threadpoolctl import threadpool_limits

        check_is_fitted(self)
        records = check_records(records, self.points_)
        # Small matrices: threaded BLAS only adds overhead (4x slower on 2 busy cores).
        with threadpool_limits(limits=1, user_api="blas"):
            return np.vstack([self._record_ll(r) for r in records])

    def _posterior(self, records: Sequence[Record]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        records = check_records(records, getattr(self, "points_", tuple(self.points)))
        key = tuple((id(r.accelerations), r.speed_kmh, r.fs, r.analysis_start) for r in records)
        memo = getattr(self, "_memo", None)
        if memo is not None and memo[0] == key and memo[1] == self.get_params().__repr__():
            return memo[2]
        ll = self.log_likelihood(records)
        post, classes = class_posterior(ll, self._hypotheses())
        result = (ll, post, classes)
        self._memo = (key, self.get_params().__repr__(), result)
        return result

    def class_scores(self, records: Sequence[Record]) -> np.ndarray:
        """Posterior over ``LABELS``, shape (n_records, 5); rows sum to 1."""
        return self._posterior(records)[2]

    def remaining_fraction(self, records: Sequence[Record], labels: Sequence[str]) -> np.ndarray:
        """Remaining damping of the damper in ``labels``, interpolated between levels.

        Returns
        -------
        ndarray, shape (n_records,)
            1.0 for "none".
        """
        ll = self._posterior(records)[0]
        labels = list(labels)
        if len(labels) != ll.shape[0]:
            raise InputDataError(f"{len(labels)} labels for {ll.shape[0]} records")
        bad = [lab for lab in labels if lab not in LABELS]
        if bad:
            raise InputDataError(f"unknown damper label(s) {bad}; valid: {list(LABELS)}")
        return interpolated_level(ll, self._hypotheses(), labels)
