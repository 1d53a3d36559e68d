"""Kalman-filter residual bank: which damper model explains the frame accelerations best.

One Kalman filter per hypothesis (healthy; each damper at several remaining
fractions) runs on the 22-state bogie model augmented with the track input of
:mod:`damperwatch.detectors.shaping` (vertical level and cross-level as
shaping filters of white noise, low-passed at the shortest track wavelength,
the trailing wheelset's delay as a Pade all-pass).  Each filter whitens the
measured frame accelerations if, and only if, its model is the right one.

Unknown track quality.  Process noise (the track intensity, set by ``sigma``)
and measurement noise are taken proportional to one unknown scale ``alpha``:
then the Kalman gain does not depend on ``alpha``, the innovations scale with
``sqrt(alpha)``, and ``alpha`` has the closed-form maximum-likelihood estimate
``mean(nu' S^-1 nu) / m`` per hypothesis.  The profiled log-likelihood

    LL = -N/2 (m log(2 pi alpha_hat) + log det S + m)

is the same whatever the track's sigma, so ``sigma`` only fixes the nominal
ratio of track to sensor noise.

A real bogie is not the model.  Each hypothesis's log-likelihood is also
profiled over ``NUISANCE`` (every corner's damping and stiffness within the
tolerance, the whole bogie's c_b, k_b, m_b, J_btheta within the mismatch):
ten more filters give the innovations' sensitivities at the nominal bogie, and
the best bounded change is a small box-constrained least-squares problem
(:func:`nuisance_design`).

Nor is a real record the model's track, speed and sensor: before the bank
runs, the nominal healthy filter's likelihood is maximised over the trailing
wheelset's delay (the logged speed is a few per cent off), the cross-level
intensity (from both rails alike to as rough as the level) and the sensor
noise, and the bank runs at that track, so the healthy class is the best
member of that family.  A failed damper is declared when its best hypothesis
beats the healthy bogie by ``margin`` log-likelihood per sample plus
``gap_sigmas`` standard errors of that lead (from the record's own per-sample
differences, so a short or noisy record's chance lead is discounted).  A
record whose ``speed_trace`` varies is scored segment by segment.

Two paths compute the innovations:

``"steady-state"`` (default)
    The discrete algebraic Riccati equation is solved once per model
    (:func:`solve_riccati`), giving a constant gain ``K``.  The predictor
    ``x[k+1] = F (I - K H) x[k] + F K y[k]`` is diagonalised into first-order
    modes, and the modes of all the models of a step (the bank, or one set of
    track-profile candidates) run together in one blocked pass
    (:func:`modal_innovations`).  Each model's filter is kept, compact, in a
    cache of 8192 (about 40 MB) across records: records whose track profile
    lands on the same delay, cross-level and noise reuse the bank.  With
    ``DAMPERWATCH_KALMAN_CACHE`` set to a directory, also across processes
    (:mod:`damperwatch.detectors.filter_store`, opt-in).
``"filterpy"``
    filterpy's ``KalmanFilter`` predict/update loop (the reference, slow),
    through :mod:`damperwatch.detectors.filterpy_adapter`, started at the
    steady-state covariance so that both run the same filter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
import scipy.linalg
import scipy.signal
from sklearn.utils.validation import check_is_fitted

from damperwatch.detectors.base import LABELS, check_records
from damperwatch.detectors.boxqp import box_qp
from damperwatch.detectors.discretise import discretise
from damperwatch.detectors.filter_store import filter_store
from damperwatch.detectors.healthy_grid import GRID_CENTRES, GRID_REFINE, in_grid_gate
from damperwatch.detectors.hypotheses import Hypothesis, check_levels, parabola_vertex
from damperwatch.detectors.lyapunov import continuous_lyapunov
from damperwatch.detectors.model_based import (
    Evidence,
    ModelBasedDetector,
    check_fraction,
    check_positive,
)
from damperwatch.detectors.point_margins import table_margin
from damperwatch.detectors.point_settings import point_set_settings
from damperwatch.detectors.riccati import solve_riccati
from damperwatch.detectors.shaping import LOWPASS_KINDS, track_input_model
from damperwatch.detectors.speed_margins import SpeedMargin, table_speed_margin
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators import CORNERS, POINTS, BogieParameters, DamperState, state_space
from damperwatch.simulators.simulate import kmh_to_ms

__all__ = ["COMMON_NUISANCE", "CROSS_LEVEL_RATIOS", "DEFAULT_MARGINS", "DIAGONAL",
           "FILTER_RUN_IN_S", "METHODS", "NOISE_RATIOS", "NUISANCE", "RECENTRE_STEP",
           "REDUCED_NUISANCE", "REMOVE_OFFSET", "SECOND_PASS_DELAYS", "SEGMENT_SPREAD",
           "TRACK_SEARCHES",
           "FilterModel", "KalmanDetector",
           "NuisanceDesign", "SteadyStateFilter", "filter_model", "modal_innovations",
           "nuisance_design", "solve_riccati", "speed_segments", "steady_state_filter"]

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
        Process noise covariance per step, ``int_0^dt e^{A s} W e^{A' s} ds`` in the
        scaled states (symmetric positive semi-definite to rounding).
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
                 wavelength_min: float | None = None, lowpass_order: int = 4,
                 delay_factor: float = 1.0, lowpass_kind: str = "butterworth") -> FilterModel:
    """Discretise the bogie plus track-input model of one hypothesis (cached).

    Parameters
    ----------
    params : BogieParameters
    damper : DamperState
    speed_kmh : float
        Running speed [km/h].
    fs : float
        Sampling rate [Hz]; the model is discretised exactly at ``dt = 1 / fs``,
        the transition matrix and the process noise (the noise integrated over
        one step) by Van Loan's matrix exponential
        (:func:`~damperwatch.detectors.discretise.discretise`).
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
    delay_factor : float
        The trailing wheelset's delay is ``delay_factor * 2 a_b / V``: a record's
        delay is off the model's when its speed or its wheelbase is.
    lowpass_kind : {"butterworth", "elliptic"}
        Shape of that low-pass
        (:func:`~damperwatch.detectors.shaping.vertical_filter`).

    Returns
    -------
    FilterModel
    """
    F, H, Q = _noise_free_model(params, damper, speed_kmh, fs, points, sigma,
                                cross_level_sigma, pade_order, wavelength_min, lowpass_order,
                                delay_factor, lowpass_kind)
    R = measurement_noise**2 * np.eye(len(points))
    dt = 1.0 / fs
    return FilterModel(F=F, H=H, Q=Q, R=R, dt=dt)


# The bank's models share their parts: the 31 models of one bank have one track model,
# and every bank of a detector the same 31 (bogie, damper state) pairs.  Cached as they
# are, read-only, so the models are built from the very same arrays.
@lru_cache(maxsize=128)
def _state_space(params: BogieParameters, damper: DamperState):
    ss = state_space(params, damper)
    for a in (ss.A, ss.B, ss.C, ss.D):
        a.setflags(write=False)
    return ss


@lru_cache(maxsize=64)
def _track_input_model(*args):
    track = track_input_model(*args)
    for a in (track.A, track.G, track.Qc, track.E):
        a.setflags(write=False)
    return track


@lru_cache(maxsize=512)
def _noise_free_model(params: BogieParameters, damper: DamperState, speed_kmh: float,
                      fs: float, points: tuple[str, ...], sigma: float,
                      cross_level_sigma: float, pade_order: int, wavelength_min: float | None,
                      lowpass_order: int, delay_factor: float,
                      lowpass_kind: str = "butterworth") -> tuple[np.ndarray, ...]:
    """``F``, ``H``, ``Q`` of :func:`filter_model`: all but the sensor noise (cached).

    The track profile tries four sensor noises per model, and these are the
    costly part (Lyapunov equation, matrix exponential).  Read-only arrays.

    The stationary covariance ``P`` (continuous Lyapunov equation) only sets
    the scaling of the states, a similarity that the innovations do not see;
    ``F`` and ``Q`` come from Van Loan's exponential in the scaled states
    (:func:`~damperwatch.detectors.discretise.discretise`), so ``Q`` is the
    positive semi-definite integral of the noise over one step and does not
    follow ``P``'s rounding (``Q = P - F P F'``, used before, cancelled to
    rounding: indefinite, and likelihoods that moved by tens on a 5 km record
    when ``P`` moved by rounding).
    """
    ss = _state_space(params, damper)
    track = _track_input_model(kmh_to_ms(speed_kmh), sigma, cross_level_sigma,
                               2 * params.a_b * delay_factor,
                               pade_order, wavelength_min, lowpass_order, lowpass_kind)
    nb, nt = ss.A.shape[0], track.A.shape[0]
    A = np.block([[ss.A, ss.B @ track.E], [np.zeros((nt, nb)), track.A]])
    G = np.vstack([np.zeros((nb, 2)), track.G])
    rows = [POINTS.index(p) for p in points]
    H = np.hstack([ss.C[rows], ss.D[rows] @ track.E])
    W = G @ track.Qc @ G.T
    P = continuous_lyapunov(A, -W)  # scipy's solver, bit for bit (lyapunov.py)
    P = 0.5 * (P + P.T)
    scale = np.sqrt(np.clip(np.diag(P), 0.0, None))
    scale[scale < 1e-12 * scale.max()] = 1.0  # unexcited states (no cross-level)
    # Scaled coordinates x = T x~, in which the exponential is taken: Q~ is then
    # accurate relative to the scaled states' unit variance.
    Ti = 1.0 / scale
    F, Q = discretise(Ti[:, None] * A * scale[None, :], Ti[:, None] * W * Ti[None, :],
                      1.0 / fs)
    H = H * scale[None, :]
    for a in (F, H, Q):
        a.setflags(write=False)
    return F, H, Q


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
        return modal_innovations([self], y)[0]


@lru_cache(maxsize=512)
def steady_state_filter(model: FilterModel) -> SteadyStateFilter:
    """Solve the Riccati equation and diagonalise the closed-loop predictor.

    Raises
    ------
    ParameterError
        If the closed loop is too close to a defective matrix to diagonalise (the
        eigenvectors' 1-norm condition number estimated above 1e10).
    """
    F, H, Q, R = model.F, model.H, model.Q, model.R
    P = solve_riccati(F, H, Q, R)
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T
    closed = F @ (np.eye(F.shape[0]) - K @ H)
    lam, V = np.linalg.eig(closed)
    # V^-1 F K by LU (getrf, getrs: what np.linalg.solve does, the same result), and the
    # LU's 1-norm condition estimate (at least cond_2(V) / n) for the guard instead of
    # an SVD of V, which took a quarter of the time of the eigendecomposition.
    getrf, getrs, gecon = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs", "gecon"),
                                                               (V,))
    lu, piv, info = getrf(V)
    rcond = gecon(lu, np.abs(V).sum(axis=0).max(), norm="1")[0] if info == 0 else 0.0
    if not rcond * 1e10 > 1.0:
        raise ParameterError("the Kalman predictor's closed loop cannot be diagonalised; "
                             "change measurement_noise slightly")
    keep = lam.imag >= 0
    weight = np.where(lam.imag > 0, 2.0, 1.0)[keep]
    forcing = getrs(lu, piv, (F @ K).astype(V.dtype))[0][keep]
    output = (H @ V)[:, keep] * weight
    return SteadyStateFilter(model=model, P=P, S=S, K=K, mu=lam[keep], forcing=forcing,
                             output=output)


@dataclass(frozen=True)
class _ModalFilter:
    """What the innovations need of a :class:`SteadyStateFilter` (a few kB, cached)."""

    mu: np.ndarray
    forcing: np.ndarray
    output: np.ndarray
    S: np.ndarray
    logdet_S: float


@lru_cache(maxsize=8192)
def _modal_filter(*model_args) -> _ModalFilter:
    """The steady-state filter of ``filter_model(*model_args)``, kept compact.

    The bank's models differ from record to record (the track profile picks
    the delay, cross-level and noise), so the large caches of ``filter_model``
    and ``steady_state_filter`` turn over; this one keeps, for 8192 models in
    about 40 MB (some 260 banks), only what :func:`modal_innovations` needs.
    With ``DAMPERWATCH_KALMAN_CACHE`` set, also kept on disk across processes
    (:mod:`~damperwatch.detectors.filter_store`; opt-in).
    """
    store = filter_store()
    key = repr(model_args) if store is not None else ""
    if store is not None:
        # Another process may have built it (DAMPERWATCH_KALMAN_CACHE, filter_store.py).
        hit = store.load(key)
        if hit is not None:
            return _ModalFilter(mu=hit["mu"], forcing=hit["forcing"], output=hit["output"],
                                S=hit["S"], logdet_S=float(hit["logdet_S"]))
    f = steady_state_filter.__wrapped__(filter_model(*model_args))
    out = _ModalFilter(mu=f.mu, forcing=f.forcing, output=f.output, S=f.S,
                       logdet_S=f.logdet_S)
    if store is not None:
        store.save(key, {"mu": out.mu, "forcing": out.forcing, "output": out.output,
                         "S": out.S, "logdet_S": np.array(out.logdet_S)})
    return out


#: Block length of :func:`modal_innovations`' recursion [samples] and the most modes
#: it runs at once (two filters of the bank; 128 modes took 1.4x as long).
_BLOCK = 64
_MODES_PER_PASS = 64
#: Bytes of the recursion's states advanced between two output products: each group's
#: samples go through its products and its recursion a few rows of blocks at a time,
#: so that they stay in the 512 kB level-2 cache (the whole group, 5 MB for 2 km at
#: 100 Hz, did not: 1.3x as long on the bank of 31).
_CHUNK_BYTES = 1 << 18
#: The blocks padded to a multiple of this, so that every chunk's row count is a
#: multiple of BLAS's row kernels (4 to 16 rows): each row then goes through the very
#: kernel it would in one product of all rows, and the sums are the same bits (checked
#: with OpenBLAS's Haswell kernels: a chunk of 193 rows gave other bits, its remainder
#: rows going through other kernels; tests/test_detectors_kalman_kspeed2.py).
_ROW_MULTIPLE = 16


def _interleaved(a: np.ndarray) -> np.ndarray:
    """A complex (r, c) array as a real (r, 2 c) one, columns re, im, re, im, ...: a
    real matrix times it, viewed as complex, is the product with ``a``."""
    out = np.empty((a.shape[0], 2 * a.shape[1]))
    out[:, 0::2] = a.real
    out[:, 1::2] = a.imag
    return out


def _mode_groups(filters: Sequence) -> list[Sequence]:
    """Consecutive filters, at most ``_MODES_PER_PASS`` modes a group (at least one filter)."""
    groups, start = [], 0
    while start < len(filters):
        stop, modes = start, 0
        while stop < len(filters) and (stop == start or
                                       modes + filters[stop].mu.size <= _MODES_PER_PASS):
            modes += filters[stop].mu.size
            stop += 1
        groups.append(filters[start:stop])
        start = stop
    return groups


def modal_innovations(filters: Sequence, y: np.ndarray) -> list[np.ndarray]:
    """Innovations of several modal steady-state filters on one record, in one pass.

    Each filter's prior estimate is a sum of first-order modes,
    ``z[k] = mu z[k-1] + g[k-1]`` with ``g = forcing @ y``, and
    ``nu = y - Re(output @ z)`` (:class:`SteadyStateFilter`).  Instead of one
    :func:`scipy.signal.lfilter` per mode, the modes of all filters run
    together: time is cut into blocks of ``_BLOCK`` samples laid side by side.
    First each block's end state from a zero start,
    ``e[b] = sum_j mu^(L-1-j) g[b L + j]``, one matrix product for all blocks;
    then the states entering the blocks, ``s[b] = mu^L s[b-1] + e[b-1]``; then
    every mode in every block is advanced from its entering state by one vector
    operation per sample.  The same sums as the sequential recursion in
    another order (only non-negative powers of ``|mu| < 1``: no growth), equal
    to it within rounding.

    Parameters
    ----------
    filters : sequence of SteadyStateFilter
        Or any object with their ``mu``, ``forcing`` and ``output``.
    y : ndarray, shape (m, n_samples)
        Measured accelerations [m/s^2], channels first.

    Returns
    -------
    list of ndarray, shape (m, n_samples)
        Each filter's innovations ``y[k] - H x_prior[k]`` from a zero initial state.
    """
    y = np.asarray(y, dtype=float)
    m, n = y.shape
    L = _BLOCK
    nb = max(1, -(-n // L))
    # The input one sample late (the prior at k uses y up to k - 1), zero-padded to
    # nb * L: by block (nb, L m) for the block ends, and with sample k = b L + j at
    # row j nbp + b for the recursion (nbp >= nb blocks, the extra ones zero).
    late = np.zeros((nb * L, m))
    late[1:n] = y[:, :n - 1].T
    by_block = late.reshape(nb, L * m)
    nbp = -(-nb // _ROW_MULTIPLE) * _ROW_MULTIPLE
    by_sample = np.zeros((L, nbp, m))
    by_sample[:, :nb] = late.reshape(nb, L, m).transpose(1, 0, 2)
    by_sample = by_sample.reshape(L * nbp, m)
    groups = _mode_groups(filters)
    mus = [np.concatenate([f.mu for f in group]) for group in groups]
    forcings = [np.concatenate([f.forcing for f in group]) for group in groups]  # (modes, m)
    # Block ends from a zero start: e[b] = sum_{j, c} y_late[b L + j, c] forcing[:, c]
    # mu^(L-1-j), one product per group with the powers folded into the forcing.
    ends, steps = [], []
    for mu, forcing in zip(mus, forcings):
        modes = mu.size
        power = np.cumprod(np.broadcast_to(mu, (L, modes)), axis=0)  # mu^(j+1)
        fold = np.empty((L, m, modes), dtype=complex)
        fold[-1] = forcing.T
        fold[:-1] = power[L - 2::-1, None, :] * forcing.T[None]
        ends.append((by_block @ _interleaved(fold.reshape(L * m, modes))).view(complex))
        steps.append(power[-1])
    # The states entering the blocks, every group at once (the same products and sums
    # element by element, in fewer calls).
    ends, step = np.concatenate(ends, axis=1), np.concatenate(steps)
    carry = np.zeros((nb, step.size), dtype=complex)
    for b in range(1, nb):
        np.multiply(carry[b - 1], step, out=carry[b])
        carry[b] += ends[b - 1]
    out: list[np.ndarray] = []
    first = 0
    for group, mu, forcing in zip(groups, mus, forcings):
        modes = mu.size
        # Real inputs times complex coefficients as real products on the interleaved
        # (re, im) view: numpy's mixed real-complex matmul casts the real operand and
        # multiplies in complex arithmetic, twice the work (measured 1.3-2x slower).
        coupling = _interleaved(forcing.T)
        # Re(output @ z) of every filter as one real product on the interleaved
        # (re, im) view of z, with the outputs block-diagonal (one block per filter).
        W = np.zeros((2 * modes, m * len(group)))
        col = 0
        for i, f in enumerate(group):
            k = f.mu.size
            W[2 * col:2 * (col + k):2, m * i:m * (i + 1)] = f.output.real.T
            W[2 * col + 1:2 * (col + k):2, m * i:m * (i + 1)] = -f.output.imag.T
            col += k
        hx = np.empty((L * nbp, m * len(group)))
        # Each block from its entering state: z[j] = mu z[j-1] + g[j], z[-1] = carry,
        # a few rows j (all blocks) at a time: g, the recursion and the outputs.
        z = np.zeros((nbp, modes), dtype=complex)
        np.multiply(carry[:, first:first + modes], mu, out=z[:nb])  # mu z[-1]
        first += modes
        buf = np.empty((nbp, modes), dtype=complex)
        rows = max(1, _CHUNK_BYTES // (16 * nbp * modes))
        for j0 in range(0, L, rows):
            j1 = min(L, j0 + rows)
            g = (by_sample[j0 * nbp:j1 * nbp] @ coupling).view(complex)
            g = g.reshape(j1 - j0, nbp, modes)
            g[0] += z
            for j in range(1, j1 - j0):
                np.multiply(g[j - 1], mu, out=buf)
                g[j] += buf
            np.matmul(g.reshape((j1 - j0) * nbp, modes).view(float), W,
                      out=hx[j0 * nbp:j1 * nbp])
            z = np.multiply(g[-1], mu)
        hx = hx.reshape(L, nbp, len(group), m)[:, :nb].transpose(2, 3, 1, 0)
        out += list(y - hx.reshape(len(group), m, nb * L)[:, :, :n])
    return out


# Nuisance profile -----------------------------------------------------------------------

#: Nuisance directions whose innovation sensitivities the bank computes at the nominal
#: bogie: each corner's damping, each corner's stiffness, then the frame's mass and pitch
#: inertia (relative changes).  The other parameters (J_bphi, m_w, k_r, c_r, k_H) move the
#: healthy-versus-fault log-likelihood gap by less than 0.01 per sample at +/-5 %.
NUISANCE: tuple[str, ...] = (*(f"damping {c}" for c in CORNERS),
                             *(f"stiffness {c}" for c in CORNERS), "m_b", "J_btheta")
#: Cross-level sigmas the track profile tries, as multiples of ``sigma`` (0.05: both rails
#: alike; a record's cross-level is unknown, from none to as rough as the level).
CROSS_LEVEL_RATIOS: tuple[float, ...] = (0.05, 0.2, 0.5, 1.0)
#: Sensor noise levels the track profile tries, as multiples of ``measurement_noise``
#: (the noise-to-track ratio of a record is unknown too).
NOISE_RATIOS: tuple[float, ...] = (0.35, 0.7, 1.4, 2.8)
#: Choices of ``KalmanDetector(track_search=)``.
TRACK_SEARCHES: tuple[str, ...] = ("grid", "fine")
#: Bounds of the ``"fine"`` track search, as multiples of ``sigma`` (cross-level) and of
#: ``measurement_noise`` (sensor noise): the grids' ends, widened a little.
FINE_CROSS_LEVEL_RATIOS: tuple[float, float] = (0.03, 1.6)
FINE_NOISE_RATIOS: tuple[float, float] = (0.25, 4.0)
#: Tolerance of the fine search in the logarithm of each ratio (about 1 %), and rounds
#: of the coordinate search (delay, cross-level, noise).
FINE_LOG_TOLERANCE = 0.01
FINE_ROUNDS = 2
#: Per-sample margin by number of points for a point set missing from
#: ``point_margins.POINT_SET_MARGINS`` (``margin=None``): the first calibration, on the
#: tuning records of ``analysis/robust_kalman.py`` (four points, and B21,B22 for fewer).
DEFAULT_MARGINS: dict[int, float] = {1: 0.02, 2: 0.02, 3: 0.02, 4: 0.0034}
#: The diagonally opposite corner of each corner (a half turn of the bogie).
DIAGONAL: dict[str, str] = {"11": "22", "22": "11", "12": "21", "21": "12"}
#: Relative step of the finite-difference sensitivities.
_SENSITIVITY_STEP = 0.03


def _sensitivity_states(params: BogieParameters) -> list[tuple[BogieParameters, DamperState]]:
    """(bogie, damper state) of each ``NUISANCE`` direction, one step off nominal."""
    up = 1.0 + _SENSITIVITY_STEP
    out = [(params, DamperState({c: up}, allow_above_one=True)) for c in CORNERS]
    out += [(params, DamperState(stiffness={c: up})) for c in CORNERS]
    out += [(params.with_changes(**{name: getattr(params, name) * up}), DamperState())
            for name in ("m_b", "J_btheta")]
    return out


@dataclass(frozen=True)
class NuisanceDesign:
    """How one hypothesis may move off its grid point, in the ``NUISANCE`` coordinates.

    The reduced parameters ``r`` are, in order: a common damping change ``g_d``
    (the test bogie's c_b), per-corner damping changes ``e_d`` (tolerance), a
    common stiffness change ``g_s`` (k_b), per-corner stiffness changes ``e_s``,
    the relative changes of m_b and J_btheta, and ``delta``, the failed damper's
    damping off its grid level [fraction of c_b].  ``theta = T r`` gives the
    change along each ``NUISANCE`` direction.  The common terms are what keeps
    a healthy bogie's asymmetry within the tolerance: each healthy corner is
    ``1 + g_d + e_d``, with ``|g_d| <= mismatch`` and ``|e_d| <= tolerance``.

    Attributes
    ----------
    T : ndarray, shape (len(NUISANCE), n_free)
        Columns of the reduced parameters that are free for this hypothesis.
    lower, upper : ndarray, shape (n_free,)
        Their bounds.
    free : ndarray of bool, shape (13,)
        Which reduced parameters are free.
    """

    T: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    free: np.ndarray


#: The reduced nuisance parameters of :class:`NuisanceDesign`, in order (fractions).
REDUCED_NUISANCE: tuple[str, ...] = (
    "c_b", *(f"damping {c}" for c in CORNERS), "k_b", *(f"stiffness {c}" for c in CORNERS),
    "m_b", "J_btheta", "failed damper")
_N_REDUCED = len(REDUCED_NUISANCE)
#: The whole-bogie terms of ``REDUCED_NUISANCE`` (c_b, k_b, m_b, J_btheta) and their indices.
COMMON_NUISANCE: tuple[str, ...] = ("c_b", "k_b", "m_b", "J_btheta")
_COMMON = np.array([REDUCED_NUISANCE.index(name) for name in COMMON_NUISANCE])
#: Choices of ``KalmanDetector(second_pass_delay=)``.
SECOND_PASS_DELAYS: tuple[str, ...] = ("search", "profiled")
#: Grid of the second pass's bogie (relative change of each ``COMMON_NUISANCE`` term):
#: coarse enough that neighbouring records share its models, fine enough that the
#: linearisation error left (second order in the step) is small.
RECENTRE_STEP = 0.025


def nuisance_design(hypothesis: Hypothesis, interval: tuple[float, float], tolerance: float,
                    mismatch: float, hold: str = "",
                    centre: np.ndarray | None = None) -> NuisanceDesign:
    """Bounds of the nuisance profile of one hypothesis.

    Parameters
    ----------
    hypothesis : Hypothesis
    interval : (float, float)
        Range of the failed damper's damping, as a fraction of the bogie's own
        c_b (ignored for "none").  Its damping is ``(level + delta) (1 + g_d)``:
        a level is relative to the test bogie's c_b, like its healthy dampers.
    tolerance, mismatch : float
        Half-widths of the per-corner and of the common (whole-bogie) changes.
    hold : str
        For "none": a corner whose own damping change is held at 0 (that corner
        exactly at the bogie's c_b); "" holds none.
    centre : ndarray, shape (4,), optional
        Relative changes of c_b, k_b, m_b and J_btheta of the bogie the bank is
        built at, off the model's (``COMMON_NUISANCE``; zero by default).  The
        common terms are then relative to that bogie, bounded so that the
        bogie's total change ``(1 + centre) (1 + g) - 1`` stays within
        ``mismatch``.

    Returns
    -------
    NuisanceDesign
    """
    full = np.zeros((len(NUISANCE), _N_REDUCED))
    full[0:4, 0] = 1.0
    full[0:4, 1:5] = np.eye(4)
    full[4:8, 5] = 1.0
    full[4:8, 6:10] = np.eye(4)
    full[8:10, 10:12] = np.eye(2)
    t, m = tolerance, mismatch
    lower = np.array([-m, -t, -t, -t, -t, -m, -t, -t, -t, -t, -m, -m, 0.0])
    upper = -lower
    if centre is not None:
        c = np.asarray(centre, dtype=float)
        lower[_COMMON] = (1.0 - m) / (1.0 + c) - 1.0
        upper[_COMMON] = (1.0 + m) / (1.0 + c) - 1.0
    if hypothesis.corner:
        i = CORNERS.index(hypothesis.corner)
        full[i] = 0.0
        full[i, 0] = hypothesis.level  # linearised (level + delta) (1 + g_d)
        full[i, 12] = 1.0
        lower[1 + i] = upper[1 + i] = 0.0
        lower[12], upper[12] = interval[0] - hypothesis.level, interval[1] - hypothesis.level
    elif hold:
        i = CORNERS.index(hold)
        lower[1 + i] = upper[1 + i] = 0.0
    free = upper > lower
    return NuisanceDesign(T=full[:, free], lower=lower[free], upper=upper[free], free=free)


#: Largest relative speed spread (max / min - 1 is at most about twice this) within one
#: segment of a record's ``speed_trace``: within +/-2 % the bank at the mean speed fits.
SEGMENT_SPREAD = 0.02
#: Seconds of every record left out of the likelihood whatever its lead-in [s]: the
#: filters start from a zero state, and a record that starts with the bogie already
#: running (a logger's CSV, no lead-in) gives every filter a start-up transient that
#: favours one hypothesis or another by chance (a damper gone scored as healthy:
#: ``analysis/kalman_run_in.py``).  Shorter than any simulated lead-in (2.9 s at
#: 250 km/h), so records with one score as before.
FILTER_RUN_IN_S = 2.0
#: Each channel's mean over the scored samples is removed before filtering (a sensor's
#: static offset; ``analysis/kalman_offsets.py``).
REMOVE_OFFSET = True


def speed_segments(trace: np.ndarray, spread: float = SEGMENT_SPREAD,
                   min_samples: int = 10) -> list[tuple[int, int]]:
    """Cut a speed trace into consecutive near-constant-speed segments.

    Each segment's speeds stay within ``1 +/- spread`` of one centre
    (``max / min <= (1 + spread) / (1 - spread)``); a segment shorter than
    ``min_samples`` is merged into the previous one.

    Parameters
    ----------
    trace : ndarray, shape (n_samples,)
        Speed per sample [km/h] (> 0).
    spread : float
        Half-width of a segment's speed band, fraction.
    min_samples : int
        Shortest segment kept on its own.

    Returns
    -------
    list of (int, int)
        ``[start, stop)`` sample indices covering ``trace``.
    """
    ratio = (1 + spread) / (1 - spread)
    out: list[list[int]] = []
    a, lo, hi = 0, trace[0], trace[0]
    for k in range(1, trace.size):
        lo, hi = min(lo, trace[k]), max(hi, trace[k])
        if hi > ratio * lo:
            out.append([a, k])
            a, lo, hi = k, trace[k], trace[k]
    out.append([a, trace.size])
    merged: list[list[int]] = []
    for seg in out:
        if merged and seg[1] - seg[0] < min_samples:
            merged[-1][1] = seg[1]
        else:
            merged.append(seg)
    if len(merged) > 1 and merged[0][1] - merged[0][0] < min_samples:
        merged[1][0] = 0
        merged.pop(0)
    return [(a, b) for a, b in merged]


def _mean_speed(rec: Record) -> float:
    """The record's speed [km/h]: ``speed_kmh``, or its ``speed_trace``'s mean after the
    lead-in (the record's own rule for ``speed_kmh`` when none is given)."""
    trace = getattr(rec, "speed_trace", None)
    if trace is None:
        return float(rec.speed_kmh)
    return float(np.mean(trace[min(rec._first_analysed(), trace.size - 1):]))


def _interval(det, h: int) -> tuple[float, float]:
    """Damping interval of hypothesis ``h`` of a fitted bank."""
    return tuple(det.hypothesis_intervals_[h])


def _batch_se(d: np.ndarray, n_batches: int = 16) -> float:
    """Standard error of ``d.sum()`` for a correlated series, from batch sums."""
    n = d.size
    if n < 2 * n_batches:
        return float(np.std(d) * math.sqrt(n))
    length = n // n_batches
    sums = d[:length * n_batches].reshape(n_batches, length).sum(axis=1)
    return float(np.std(sums, ddof=1) * math.sqrt(n / length))


def _profiled_ll(q: float, logdet_sum: float, n: int, m: int) -> float:
    """Gaussian log-likelihood of ``n`` innovations of dimension ``m`` with the intensity
    scale profiled out: ``q`` is their sum of ``nu' S^-1 nu``, ``logdet_sum`` of ``log det S``."""
    alpha = q / (n * m)  # ML estimate of the common track/sensor intensity scale
    return -0.5 * (n * m * math.log(2 * math.pi * alpha) + logdet_sum + n * m)


@dataclass(frozen=True)
class _Profile:
    """Profiled bank of one record (or, stacked, of several: a leading record axis).

    ``ll``/``theta``: the failed damper free within its interval; ``ll_grid``/
    ``theta_grid``: held at its grid level (the nominal bogie as in ``ll``);
    ``ll_held``/``theta_held``: the healthy bogie with each corner in turn held at
    the bogie's own c_b.  ``n``: innovations scored.  ``track``: delay factor,
    cross-level sigma [m] and sensor noise [m/s^2] the bank ran at.  ``gap_se``:
    standard error of the best fault's log-likelihood lead over the healthy bogie.
    """

    ll: np.ndarray
    theta: np.ndarray
    ll_grid: np.ndarray
    theta_grid: np.ndarray
    ll_held: np.ndarray
    theta_held: np.ndarray
    n: int
    track: np.ndarray
    gap_se: np.ndarray


def _best_fits(profiles: list[_Profile]) -> tuple[_Profile, np.ndarray]:
    """Each hypothesis's best fit over several passes of the bank on one record, and the
    pass each class-decision fit (``ll``) comes from, shape (n_hypotheses,)."""
    if len(profiles) == 1:
        return profiles[0], np.zeros(profiles[0].ll.size, dtype=int)
    fields = {}
    for ll_name, theta_name in (("ll", "theta"), ("ll_grid", "theta_grid"),
                                ("ll_held", "theta_held")):
        ll = np.stack([getattr(p, ll_name) for p in profiles])
        which = np.argmax(ll, axis=0)  # the first pass on a tie
        cols = np.arange(ll.shape[1])
        fields[ll_name] = ll[which, cols]
        fields[theta_name] = np.stack([getattr(p, theta_name) for p in profiles])[which, cols]
        if ll_name == "ll":
            source = which
    return _Profile(**fields, n=profiles[0].n, track=profiles[source[0]].track,
                    gap_se=np.zeros(())), source


@dataclass(frozen=True)
class _BankPass:
    """What one pass of the bank leaves for the per-sample log-likelihoods."""

    bank: list  # _Innovations of each hypothesis
    J: np.ndarray | None  # (p, m, n) innovation sensitivities
    g: np.ndarray | None  # (p,) log det S sensitivities per sample
    centre: np.ndarray | None
    theta: np.ndarray  # (n_hypotheses, len(REDUCED_NUISANCE)), relative to ``centre``


@dataclass(frozen=True)
class _Innovations:
    """Innovations of one model after the lead-in, with their covariance."""

    nu: np.ndarray  # (m, n)
    S: np.ndarray  # (m, m), steady state
    logdet_sum: float  # sum over the n steps of log det S_k


class KalmanDetector(ModelBasedDetector):
    """Bank of Kalman filters, one per damper hypothesis, scored by innovation likelihood.

    Each hypothesis's log-likelihood is *profiled* over the nuisance of a real
    bogie (``NUISANCE``: every corner's damping and stiffness within
    ``tolerance``, the whole bogie's c_b, k_b, m_b and J_btheta within
    ``mismatch``): the innovations are linear in small parameter changes, with
    sensitivities from one filter per direction at the nominal bogie, and the
    best bounded change is a small box-constrained least-squares problem.

    Parameters
    ----------
    points : tuple of str
        Measured frame points fed to the filters (names from ``POINTS``).
    levels : sequence of float
        Remaining damping fractions of the failed-damper hypotheses, in [0, 1);
        each covers the damping range up to halfway to its neighbours (the top
        one up to halfway to the healthy band ``1 - tolerance - mismatch``).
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
        Half-width of each healthy corner's damping and stiffness off the
        bogie's own (fraction), profiled out.
    mismatch : float
        Half-width of the test bogie's c_b, k_b, m_b and J_btheta off the
        model's (fraction), profiled out.  ``tolerance = mismatch = 0`` runs the
        plain bank.  10 %: the width of the family of bogies the default margins
        hold over (every Table 1 parameter within 10 %).
    wavelength_min : float or None
        Shortest track wavelength [m]: the track spectra are low-passed there
        (:func:`~damperwatch.detectors.shaping.track_input_model`).  3 m, where
        the paper's synthesis (and so every record of this package) stops;
        without it the model expects frame vibration the track does not excite
        and a slightly failed damper, which transmits less of it, fits a healthy
        record better.  None keeps the ORE B176 spectrum at all wavelengths.
    lowpass_order : int or None
        Order of that low-pass.  None (default): the point set's
        (:mod:`~damperwatch.detectors.point_settings`): 8 for an axle pair alone
        (B11,B12 or B21,B22), closer to the records' sharp cut at 3 m, 4 for every
        other set (what their margins were set with).
    lowpass : {"butterworth", "elliptic"} or None
        Shape of that low-pass
        (:func:`~damperwatch.detectors.shaping.vertical_filter`; the elliptic is
        as sharp as the records' cut with the same states).  None (default): the
        point set's.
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
        Fast constant-gain path, or filterpy's predict/update loop started at the
        steady-state covariance (the reference implementation of the same filter).
    margin : float or None
        Log-likelihood per sample by which the best failed damper must beat the
        healthy bogie (on top of ``gap_sigmas`` standard errors) for a fault
        score of 0.5, without training records.  None (default): the margin of
        the points given, ``POINT_SET_MARGINS`` of
        :mod:`~damperwatch.detectors.point_margins`, set for a 1 % false-alarm
        rate on simulated healthy bogies around Table 1 under the hard
        conditions, at the default settings; a set not in the table takes
        ``DEFAULT_MARGINS`` by the number of points.  For another bogie or other
        settings, :func:`~damperwatch.detectors.point_margins.simulated_margin`
        (or ``fit`` on healthy records) sets the margin for them.
    false_alarm_rate : float
        Target false-alarm rate of ``fit(healthy_records)``: the learned margin
        is that quantile of the healthy records' gaps.
    temperature : float
        Log-likelihood per sample that changes the class log-odds by 1 (how
        soft the class scores are; does not move the decision at 0.5).
    threshold : float
        Fault score ``1 - P(none)`` above which a damper is declared failed.
    delay_range : float
        Half-width of the trailing wheelset's delay profile, as a fraction of
        the model's ``2 a_b / V``: the delay is searched on seven points over
        ``1 +/- delay_range`` (then half a step either side of the best) with
        the healthy model.  A given speed off by a few per cent, or a wheelbase
        that is not the model's, moves the delay; 0 uses the model's.  None
        (default): the point set's, 0.03 for an axle pair alone (one axle fixes the
        front wheelset's delay weakly, and a wider search takes up misfit),
        0.05 for every other set.
    profile_track : bool
        Also profile the cross-level intensity (``CROSS_LEVEL_RATIOS`` of
        ``sigma``, from both rails alike to as rough as the level) and the
        sensor noise (``NOISE_RATIOS`` of ``measurement_noise``) with the
        healthy model, so that the healthy class is the best member of that
        family.
    gap_sigmas : float
        Standard errors of the best fault's log-likelihood lead over the
        healthy bogie (per record, from batch means of the per-sample
        differences: Vuong's test of two non-nested models) that a fault needs
        on top of ``margin``: the threshold scales with the record's own
        evidence, so it holds for any points, length and speed.
    relinearise : bool
        Profile the nuisance twice: the second time with the whole bank rebuilt
        at the bogie the first pass's healthy profile found (c_b, k_b, m_b and
        J_btheta rounded to ``RECENTRE_STEP``; the track profile too), within
        the same ``mismatch`` box.  The innovations are linear in the nuisance
        only near the bogie the bank is built at; a bogie 9 % heavier with 9 %
        softer springs was read as a failed damper without it.  About twice
        the time of one pass.
    second_pass_delay : {"search", "profiled"} or None
        The second pass's trailing-wheelset delay: "search" searches it again
        with the plain healthy model at the new bogie; "profiled" also runs the
        bank at the first pass's delay and keeps whichever gives the better
        profiled healthy fit (the search alone goes astray on a few healthy
        records, which then set a flat margin: seed 801 record 80).  One more
        set of 11 models per record.  None (default): the point set's,
        "profiled" for the four corners and all five points (their margins
        were set with it), "search" for every other set
        (:mod:`~damperwatch.detectors.point_settings`).
    fault_tracks : bool or None
        Also run the bank at the track (delay, cross-level, noise) that fits the
        best fault and at the one that fits its diagonal partner, every
        hypothesis keeping its best fit: seen from one axle, a failed damper and
        the diagonally opposite one differ only in the phase of the front/rear
        delay, which the healthy model's delay search blurs.  About twice the
        time.  None (default): the point set's, True for an axle pair alone
        (:mod:`~damperwatch.detectors.point_settings`), False for every other set.
    speed_margin : bool
        With no ``margin`` given, decide on the point set's margin that follows
        the running speed (:mod:`~damperwatch.detectors.speed_margins`; the four
        corners and all five points) instead of its flat one.  Opt-in: on the
        calibration family it finds a 20 % damper loss far more often, but
        beyond that family (5 % sensor noise, tolerances of 10 %, parameters
        15 % off, a track of 0.5-3.5 mm) it raised up to 20 % false alarms in a
        row where the flat margin raised up to 4 % (seed 2780; 6 % on seed 2799:
        ``docs/evaluation.md``, "Four corners and all five").  Ignored for a set
        without one and when healthy records are given to :meth:`fit`; the speed
        margins were set without the healthy grid, so not with ``healthy_grid``.
    track_search : {"grid", "fine"} or None
        How the track profile finds a record's cross-level sigma, sensor noise and
        delay.  ``"grid"``: one pass over ``DELAY_FACTORS``, then
        ``CROSS_LEVEL_RATIOS``, then ``NOISE_RATIOS`` (what every installed
        margin was set with).  ``"fine"``: bounded scalar searches of each
        (:func:`scipy.optimize.minimize_scalar`, to about 1 % of each ratio),
        ``FINE_ROUNDS`` rounds, the delay searched again at the cross-level and
        noise found.  On a long record the grid's steps (2 to 2.5 times) can leave
        the healthy model hundreds of nats below its best, which a failed damper's
        roll coupling takes up.  Held out for B21,B22 (protocol 5,
        ``docs/evaluation.md``) it found about as many failed dampers as the grid at
        equal false alarms, at twice the time, so no point set uses it.  None
        (default): the point set's (:mod:`~damperwatch.detectors.point_settings`).
    healthy_grid : bool or None
        Score a record whose default decision statistic lies in ``GRID_GATE``
        again with the bank at the 27 centres of the bogie's c_b, k_b and m_b, then
        at the healthy bogie's best centre with J_btheta one step down and up
        (:mod:`~damperwatch.detectors.healthy_grid`), every hypothesis keeping its
        best fit: one linearisation about the model's bogie misreads a bogie
        several per cent off in several common terms at once.  About 11 times the
        default's time on the records it runs for (29 bank passes).  With no
        ``margin`` given, the point set's ``GRID_POINT_SET_MARGINS`` entry (the flat
        one for a set without it).  None (default): the point set's
        (:mod:`~damperwatch.detectors.point_settings`, ``GRID_SETS``).  Not used by
        :meth:`nuisance_estimates`.

    Attributes
    ----------
    points_ : tuple of str
    hypothesis_labels_ : ndarray of str, shape (n_hypotheses,)
        Class of each hypothesis of the bank.
    hypothesis_corners_ : ndarray of str, shape (n_hypotheses,)
        The corner whose damping it varies ("" for the nominal bogie).
    hypothesis_levels_ : ndarray, shape (n_hypotheses,)
        That corner's damping fraction (grid point).
    hypothesis_intervals_ : ndarray, shape (n_hypotheses, 2)
        Damping range each fault hypothesis covers (1, 1 for "none").
    margin_ : float
        The flat margin: learned from healthy records, else ``margin``, else the
        point set's ``POINT_SET_MARGINS`` entry.
    margin_curve_ : SpeedMargin or None
        With ``speed_margin`` and no margin given or learned, the point set's
        speed margin (:mod:`~damperwatch.detectors.speed_margins`), used instead
        of ``margin_`` where there is one (:meth:`decision_margin`).
    n_training_records_ : int
        Healthy records the margin was learned from (0: the default).
    """

    name = "kalman"
    #: Types a saved model holds beyond skops' safe set (collected by persistence.py).
    trusted_types: tuple[str, ...] = ("damperwatch.simulators.parameters.BogieParameters",)

    def __init__(self, points: Sequence[str] = ("B11", "B12", "B21", "B22"),
                 levels: Sequence[float] = (0.0, 0.2, 0.4, 0.6, 0.8),
                 params: BogieParameters | None = None, sigma: float = 1.4e-3,
                 cross_level_sigma: float = 0.7e-3, measurement_noise: float = 0.02,
                 tolerance: float = 0.05, mismatch: float = 0.10,
                 wavelength_min: float | None = 3.0, lowpass_order: int | None = None,
                 pade_order: int = 6, max_fs: float = 100.0, speed_resolution: float = 1.0,
                 method: str = "steady-state", margin: float | None = None,
                 false_alarm_rate: float = 0.01, temperature: float = 0.005,
                 threshold: float = 0.5, delay_range: float | None = None,
                 profile_track: bool = True, gap_sigmas: float = 3.0,
                 relinearise: bool = True, second_pass_delay: str | None = None,
                 fault_tracks: bool | None = None, speed_margin: bool = False,
                 healthy_grid: bool | None = None, lowpass: str | None = None,
                 track_search: str | None = None) -> None:
        self.points = points
        self.levels = levels
        self.params = params
        self.sigma = sigma
        self.cross_level_sigma = cross_level_sigma
        self.measurement_noise = measurement_noise
        self.tolerance = tolerance
        self.mismatch = mismatch
        self.wavelength_min = wavelength_min
        self.lowpass_order = lowpass_order
        self.pade_order = pade_order
        self.max_fs = max_fs
        self.speed_resolution = speed_resolution
        self.method = method
        self.margin = margin
        self.false_alarm_rate = false_alarm_rate
        self.temperature = temperature
        self.threshold = threshold
        self.delay_range = delay_range
        self.profile_track = profile_track
        self.gap_sigmas = gap_sigmas
        self.relinearise = relinearise
        self.second_pass_delay = second_pass_delay
        self.fault_tracks = fault_tracks
        self.speed_margin = speed_margin
        self.healthy_grid = healthy_grid
        self.lowpass = lowpass
        self.track_search = track_search

    # fitting ---------------------------------------------------------------------------

    def _validate(self) -> None:
        self._validate_common()
        check_positive("sigma", self.sigma, "m")
        check_positive("cross_level_sigma", self.cross_level_sigma, "m", allow_zero=True)
        check_positive("measurement_noise", self.measurement_noise, "m/s^2")
        check_positive("speed_resolution", self.speed_resolution, "km/h")
        check_positive("max_fs", self.max_fs, "Hz")
        check_positive("temperature", self.temperature, "per sample")
        if self.method not in METHODS:
            raise ParameterError(f"unknown method {self.method!r}; choose one of {list(METHODS)}")
        if self.delay_range is not None:
            check_fraction("delay_range", self.delay_range, 0.5)
        if self.lowpass_order is not None and not isinstance(self.lowpass_order,
                                                             (int, np.integer)):
            raise ParameterError(f"lowpass_order must be an integer or None, got "
                                 f"{self.lowpass_order!r}")
        if self.track_search is not None and self.track_search not in TRACK_SEARCHES:
            raise ParameterError(f"unknown track_search {self.track_search!r}; choose one of "
                                 f"{list(TRACK_SEARCHES)}")
        if self.lowpass is not None and self.lowpass not in LOWPASS_KINDS:
            raise ParameterError(f"unknown lowpass {self.lowpass!r}; choose one of "
                                 f"{list(LOWPASS_KINDS)}")
        check_positive("gap_sigmas", self.gap_sigmas, "", allow_zero=True)
        if self.second_pass_delay is not None and \
                self.second_pass_delay not in SECOND_PASS_DELAYS:
            raise ParameterError(f"unknown second_pass_delay {self.second_pass_delay!r}; "
                                 f"choose one of {list(SECOND_PASS_DELAYS)}")
        for name in ("fault_tracks", "healthy_grid"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, (bool, np.bool_)):
                raise ParameterError(f"{name} must be True, False or None, got {value!r}")
        for name in ("profile_track", "relinearise", "speed_margin"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ParameterError(f"{name} must be True or False, got "
                                     f"{getattr(self, name)!r}")
        healthy = 1.0 - self.tolerance - self.mismatch
        lv = check_levels(self.levels)
        if lv.max() >= healthy:
            raise ParameterError(
                f"fault levels must lie below 1 - tolerance - mismatch = {healthy:g} (a damper "
                f"within the healthy band is not failed), got a level of {lv.max():g}")
        if self.wavelength_min is not None:
            track_input_model(10.0, self.sigma, self.cross_level_sigma, 2.5, self.pade_order,
                              self.wavelength_min, self._setting("lowpass_order"),
                              self._setting("lowpass"))

    def fit(self, records: Sequence[Record] | None = None,
            y: Sequence[str] | None = None) -> KalmanDetector:
        """Set up the hypothesis grid; with healthy records, learn the decision margin.

        Parameters
        ----------
        records : sequence of Record, optional
            Healthy records of the line and bogie type (or labelled records with
            ``y``; only those labelled "none" are used).  The margin becomes the
            ``1 - false_alarm_rate`` quantile of their gaps (best failed damper
            minus healthy, log-likelihood per sample); meaningful with at least
            about ``1 / false_alarm_rate`` records.  None or empty: ``margin``.
        y : sequence of str, optional
            Labels of ``records``.

        Returns
        -------
        self
        """
        self._validate()
        hyps = self._set_hypotheses()
        lv = check_levels(self.levels)
        top = lv[-1]
        edges = np.concatenate([[0.0], 0.5 * (lv[1:] + lv[:-1]), [top]])
        self.hypothesis_intervals_ = np.array(
            [(1.0, 1.0) if not h.corner else
             (edges[np.searchsorted(lv, h.level)], edges[np.searchsorted(lv, h.level) + 1])
             for h in hyps])
        self.margin_ = self._default_margin()
        self.margin_curve_ = (table_speed_margin(self.points_)
                              if self.margin is None and self.speed_margin
                              else None)
        if self.margin_curve_ is not None and self._grid():
            raise ParameterError(
                "speed_margin=True with the healthy grid: the speed margins were set without "
                "it; pass healthy_grid=False to decide on them, or speed_margin=False")
        self.n_training_records_ = 0
        records = self._healthy_records(records, y)
        if not records:
            return self
        self.margin_ = self._margin_quantile(self._statistic(self._scan(records)))
        self.margin_curve_ = None
        self.n_training_records_ = len(records)
        return self

    def decision_statistic(self, records: Sequence[Record]) -> np.ndarray:
        """How far each record's best failed damper beats the healthy bogie, per sample.

        The best fault's profiled log-likelihood lead over the healthy bogie per
        sample, less ``gap_sigmas`` standard errors of that lead: a damper is
        declared failed when this exceeds ``margin_``.  On healthy records its
        upper quantile is the margin a false-alarm target needs (:meth:`fit`,
        :func:`simulated_margin`).

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.

        Returns
        -------
        ndarray, shape (n_records,)
            Log-likelihood per sample (dimensionless).
        """
        check_is_fitted(self)
        return self._statistic(self._scan(check_records(records, self.points_)))

    def _statistic(self, prof: _Profile) -> np.ndarray:
        lead, se = self._lead_and_se(prof)
        return lead - self.gap_sigmas * se

    def _profile_statistic(self, prof: _Profile) -> float:
        """:meth:`_statistic` of one record's profile (not stacked)."""
        cls = self._class_ll(prof.ll[None])
        lead = (cls[0, 1:].max() - cls[0, 0]) / prof.n
        return float(lead - self.gap_sigmas * prof.gap_se / prof.n)

    def _lead_and_se(self, prof: _Profile) -> tuple[np.ndarray, np.ndarray]:
        """Best fault's log-likelihood lead over healthy per sample, and its standard
        error per sample, each shape (n_records,)."""
        cls = self._class_ll(prof.ll)
        return (cls[:, 1:].max(axis=1) - cls[:, 0]) / prof.n, prof.gap_se / prof.n

    def _default_margin(self) -> float:
        """``margin``; if None, the point set's ``POINT_SET_MARGINS`` entry, else (a set
        not in the table) ``DEFAULT_MARGINS`` by the number of points."""
        if self.margin is not None:
            return float(self.margin)
        tabled = table_margin(self.points_, healthy_grid=True) if self._grid() else None
        if tabled is None:
            tabled = table_margin(self.points_)
        return DEFAULT_MARGINS[min(len(self.points_), 4)] if tabled is None else tabled

    # scoring ---------------------------------------------------------------------------

    def _setting(self, name: str):
        """``lowpass_order``, ``lowpass``, ``track_search``, ``delay_range``,
        ``fault_tracks``, ``second_pass_delay`` or ``healthy_grid`` as given, or (None)
        the point set's own (:func:`~damperwatch.detectors.point_settings.point_set_settings`)."""
        value = getattr(self, name, None)  # None in a model saved before it existed
        if value is not None:
            return value
        points = getattr(self, "points_", self.points)
        return point_set_settings(points)[name]

    def _profiled(self) -> bool:
        return self.tolerance > 0 or self.mismatch > 0

    def _grid(self) -> bool:
        """Whether records near the margin are scored again by the healthy grid."""
        return bool(self._setting("healthy_grid")) and self._profiled()

    def _model(self, params: BogieParameters, damper: DamperState, speed: float,
               fs: float, track: tuple[float, float, float] | None = None) -> FilterModel:
        return filter_model(*self._model_key(params, damper, speed, fs, track))

    def _model_key(self, params: BogieParameters, damper: DamperState, speed: float,
                   fs: float, track: tuple[float, float, float] | None = None) -> tuple:
        """The arguments of :func:`filter_model` for one model (its cache key)."""
        delay, xl, noise = track or (1.0, self.cross_level_sigma, self.measurement_noise)
        return (params, damper, speed, float(fs), self.points_, float(self.sigma),
                float(xl), float(noise), int(self.pade_order), self.wavelength_min,
                int(self._setting("lowpass_order")), float(delay),
                str(self._setting("lowpass")))

    def _speed(self, speed_kmh: float) -> float:
        v = round(float(speed_kmh) / self.speed_resolution) * self.speed_resolution
        if v <= 0:
            raise InputDataError(f"speed {speed_kmh!r} km/h is not a running speed")
        return float(v)

    def filter_models(self, speed_kmh: float, fs: float,
                      track: tuple[float, float, float] | None = None) -> list[FilterModel]:
        """The bank's discrete models at a speed [km/h] and sampling rate [Hz] (cached).

        Parameters
        ----------
        speed_kmh : float
            Running speed [km/h].
        fs : float
            Sampling rate of the filters [Hz].
        track : (float, float, float), optional
            Delay factor, cross-level sigma [m] and sensor noise [m/s^2] of the
            track and sensor model (:meth:`track_estimates`); the parameters'
            values by default.

        Returns
        -------
        list of FilterModel
            One per hypothesis (order of ``hypothesis_labels_``), then, when the
            nuisance is profiled, one per ``NUISANCE`` direction.
        """
        check_is_fitted(self)
        return [filter_model(*key) for key in self._bank_keys(speed_kmh, fs, track)]

    def _bank_keys(self, speed_kmh: float, fs: float,
                   track: tuple[float, float, float] | None = None,
                   centre: np.ndarray | None = None) -> list[tuple]:
        """:func:`filter_model` arguments of the bank's models, in ``filter_models`` order
        (at the bogie ``centre`` off the model's, :meth:`_centred_bogie`)."""
        v = self._speed(speed_kmh)
        p = self._centred_bogie(centre)
        keys = [self._model_key(p, h.damper, v, fs, track) for h in self._hypotheses()]
        if self._profiled():
            keys += [self._model_key(q, d, v, fs, track) for q, d in _sensitivity_states(p)]
        return keys

    def _centred_bogie(self, centre: np.ndarray | None) -> BogieParameters:
        """The model's bogie with c_b, k_b, m_b and J_btheta changed by ``centre`` (relative)."""
        p = self._bogie()
        if centre is None or not np.any(centre):
            return p
        return replace(p, **{name: getattr(p, name) * (1.0 + float(c))
                             for name, c in zip(COMMON_NUISANCE, centre)})

    def _track_profile(self, y: np.ndarray, start: int, speed: float, fs: float,
                       family: bool = True, centre: np.ndarray | None = None,
                       delay: float | None = None,
                       damper: DamperState | None = None) -> tuple[float, float, float]:
        """Delay factor, cross-level sigma and sensor noise that fit the healthy model best
        (or, with ``damper``, that model with those dampers).

        Coordinate search of the nominal healthy filter's likelihood (its
        intensity scale profiled out) over ``DELAY_FACTORS`` (then half a step
        either side of the best), ``CROSS_LEVEL_RATIOS`` and ``NOISE_RATIOS``.
        The bank then runs at that track: the healthy class is the best member
        of a family of tracks, delays and sensors, and a fault must explain the
        record better than that member does.
        """
        p = self._centred_bogie(centre)
        m, n = y.shape[0], y.shape[1] - start
        cache: dict = {}

        def scores(tracks) -> list[float]:
            """Profiled log-likelihood of each of ``tracks`` (new ones run at once)."""
            keys = [tuple(round(x, 12) for x in track) for track in tracks]
            todo = [k for k in dict.fromkeys(keys) if k not in cache]
            runs = self._innovations_batch(
                [self._model_key(p, damper or DamperState(), speed, fs, k) for k in todo],
                y, start) if todo else []
            for k, run in zip(todo, runs):
                c = float(np.sum((run.nu @ run.nu.T) * np.linalg.inv(run.S)))
                cache[k] = _profiled_ll(c, run.logdet_sum, n, m)
            return [cache[k] for k in keys]

        def best_of(tracks):
            """The first of ``tracks`` with the highest likelihood."""
            return tracks[int(np.argmax(scores(tracks)))]

        best = (1.0 if delay is None else float(delay), float(self.cross_level_sigma),
                float(self.measurement_noise))
        delay_range = self._setting("delay_range")
        if self._setting("track_search") == "fine":
            return self._fine_track(best, scores, best_of,
                                    delay_range if delay is None else 0.0,
                                    self.profile_track and family)
        if delay_range > 0 and delay is None:
            step = delay_range / 3
            d = best_of([(1.0 + k * step, *best[1:]) for k in range(-3, 4)])[0]
            best = best_of([(x, *best[1:]) for x in (d - step / 2, d, d + step / 2)])
        if self.profile_track and family:
            best = best_of([(best[0], r * self.sigma, best[2]) for r in CROSS_LEVEL_RATIOS])
            best = best_of([(*best[:2], r * self.measurement_noise) for r in NOISE_RATIOS])
        # As found (the bank's models are built at these values, not at the rounded
        # ones of the profile's: likelihoods follow rounding-level changes of a
        # model, see _noise_free_model).
        return best

    def _fine_track(self, best: tuple[float, float, float], scores, best_of,
                    delay_range: float, family: bool) -> tuple[float, float, float]:
        """``track_search="fine"``: coordinate search by bounded scalar minimisations.

        ``scores`` and ``best_of`` (of :meth:`_track_profile`) give the profiled
        log-likelihood of each of a list of tracks and the best of them.  The grid's
        best is the start; each coordinate is
        then searched in the logarithm of its ratio (the delay in its factor, within
        ``delay_range``), and a step is kept only where it fits better than where it
        started.
        """
        import scipy.optimize

        def value(track) -> float:
            return scores([track])[0]

        def search(track, index: int, lo: float, hi: float, log: bool) -> tuple:
            def f(x: float) -> float:
                t = list(track)
                t[index] = math.exp(x) if log else x
                return -value(tuple(t))
            a, b = (math.log(lo), math.log(hi)) if log else (lo, hi)
            tol = FINE_LOG_TOLERANCE if log else FINE_LOG_TOLERANCE * delay_range / 3
            res = scipy.optimize.minimize_scalar(f, bounds=(a, b), method="bounded",
                                                 options={"xatol": tol})
            if -res.fun > value(track):
                t = list(track)
                t[index] = math.exp(res.x) if log else float(res.x)
                return tuple(t)
            return track

        if delay_range > 0:  # the grid's delay first: the likelihood has side maxima
            step = delay_range / 3
            best = best_of([(1.0 + k * step, *best[1:]) for k in range(-3, 4)])
        if family:
            best = best_of([(best[0], r * self.sigma, best[2]) for r in CROSS_LEVEL_RATIOS])
            best = best_of([(*best[:2], r * self.measurement_noise) for r in NOISE_RATIOS])
        for _ in range(FINE_ROUNDS):
            if delay_range > 0:
                best = search(best, 0, 1.0 - delay_range, 1.0 + delay_range, False)
            if family:
                lo, hi = FINE_CROSS_LEVEL_RATIOS
                best = search(best, 1, lo * self.sigma, hi * self.sigma, True)
                lo, hi = FINE_NOISE_RATIOS
                best = search(best, 2, lo * self.measurement_noise,
                              hi * self.measurement_noise, True)
        return tuple(float(x) for x in best)

    def _innovations_batch(self, keys: list[tuple], y: np.ndarray,
                           start: int) -> list[_Innovations]:
        """Innovations after ``start`` of the models ``filter_model(*key)``, all in one pass."""
        if self.method != "steady-state":
            return [self._innovations(filter_model(*key), y, start) for key in keys]
        filters = [_modal_filter(*key) for key in keys]
        return [_Innovations(nu[:, start:], f.S, f.logdet_S * (nu.shape[1] - start))
                for f, nu in zip(filters, modal_innovations(filters, y))]

    def _innovations(self, model: FilterModel, y: np.ndarray, start: int) -> _Innovations:
        if self.method == "steady-state":
            filt = steady_state_filter(model)
            nu = filt.innovations(y)[:, start:]
            return _Innovations(nu, filt.S, filt.logdet_S * nu.shape[1])
        from damperwatch.detectors.filterpy_adapter import run_filterpy

        # Started at the steady-state posterior covariance, filterpy runs the same filter
        # as the fast path from the first sample.  From P0 = Q it would converge only
        # over tens of seconds (slowest closed-loop mode |mu| = 0.998 per 10 ms step,
        # a long-wavelength track state), and the finite-difference sensitivities
        # would amplify that start-up transient (tests check the convergence itself).
        filt = steady_state_filter(model)
        run = run_filterpy(model.F, model.H, model.Q, model.R, y.T,
                           P0=filt.P - filt.K @ filt.S @ filt.K.T)
        m = y.shape[0]
        # log det S_k from filterpy's per-step log-likelihood.
        logdet = float(np.sum(-2 * run.log_likelihood[start:] - run.mahalanobis_sq[start:]
                              - m * math.log(2 * math.pi)))
        return _Innovations(run.innovations[start:].T, run.S, logdet)

    def _record_profile(self, rec: Record, family: bool = True, grid: bool = False) -> _Profile:
        """Profile every hypothesis of the bank over the nuisance, for one record.

        A record with a ``speed_trace`` that varies by more than
        ``SEGMENT_SPREAD`` is cut into near-constant-speed segments, each
        scored by its own bank at its mean speed (filters started
        ``rec.analysis_start`` before the segment, that much run-in discarded);
        the segments' log-likelihoods add up.  ``grid``: each segment by the
        healthy grid (:meth:`_grid_profile`).
        """
        step = max(1, math.floor(rec.fs / self.max_fs + 1e-9))
        y = rec.select(self.points_).accelerations[:, ::step]
        fs = rec.fs / step
        # The filters' own start-up is left out even where the record has no lead-in.
        start = math.ceil(max(rec.analysis_start, FILTER_RUN_IN_S) * fs - 1e-9)
        if REMOVE_OFFSET and y.shape[1] > start:
            # A frame's vertical acceleration averages to ~0 over a run (its velocity is
            # bounded); a sensor's static offset is not in the model and would be read
            # as a misfit (0.05 m/s^2 moved a healthy statistic by up to +0.12).
            y = y - y[:, start:].mean(axis=1, keepdims=True)
        if y.shape[1] - start < 10:
            raise InputDataError(
                f"record has {y.shape[1]} samples ({y.shape[1] / fs:.2f} s) but its lead-in "
                f"(or the filters' {FILTER_RUN_IN_S:g} s start-up) ends at sample {start}; "
                "it needs samples after it to be scored: use a longer record"
            )
        trace = getattr(rec, "speed_trace", None)
        if trace is None:
            return self._segment_profile(y, start, float(rec.speed_kmh), fs, family, grid)
        trace = np.asarray(trace, dtype=float)[::step]
        if trace.shape != (y.shape[1],) or not np.all(np.isfinite(trace) & (trace > 0)):
            raise InputDataError(f"speed_trace must hold {rec.n_samples} positive speeds in "
                                 "km/h, one per sample")
        bounds = speed_segments(trace[start:], min_samples=max(10, start))
        parts = []
        for a, b in bounds:
            a, b = a + start, b + start
            run_in = min(a, start)
            parts.append(self._segment_profile(y[:, a - run_in:b], run_in,
                                               float(np.mean(trace[a:b])), fs, family, grid))
        n = np.array([p.n for p in parts])
        w = n / n.sum()
        return _Profile(
            ll=sum(p.ll for p in parts), theta=sum(wk * p.theta for wk, p in zip(w, parts)),
            ll_grid=sum(p.ll_grid for p in parts),
            theta_grid=sum(wk * p.theta_grid for wk, p in zip(w, parts)),
            ll_held=sum(p.ll_held for p in parts),
            theta_held=sum(wk * p.theta_held for wk, p in zip(w, parts)), n=int(n.sum()),
            track=sum(wk * p.track for wk, p in zip(w, parts)),
            gap_se=np.sqrt(sum(p.gap_se**2 for p in parts)))

    def _segment_profile(self, y: np.ndarray, start: int, speed_kmh: float,
                         fs: float, family: bool = True, grid: bool = False) -> _Profile:
        """The bank over ``y[:, start:]`` at one speed [km/h] (``y`` shape (m, n_samples)).

        With ``relinearise``, the track profile and the bank run a second time
        at the bogie the first pass's healthy profile found (its common terms
        rounded to ``RECENTRE_STEP``), and each hypothesis keeps the better of
        its two fits: the innovations are linear in the nuisance only near the
        bogie the sensitivities are taken at, and a bogie several per cent off
        in two terms at once (m_b up and k_b down) was fitted worse as healthy
        than as a failed damper.  A failed damper's own fit stays at the
        model's bogie when that is better (the healthy fit moves the bogie to
        take up the fault).  ``grid``: :meth:`_grid_profile` instead.
        """
        if grid:
            return self._grid_profile(y, start, speed_kmh, fs, family)
        track = self._track_profile(y, start, self._speed(speed_kmh), fs, family)
        passes = [self._bank_profile(y, start, speed_kmh, fs, track, None)]
        if self.relinearise and self._profiled():
            centre = np.round(passes[0][0].theta[0, _COMMON] / RECENTRE_STEP) * RECENTRE_STEP
            centre = np.round(centre, 12) + 0.0  # a stable cache key; no -0.0
            if np.any(centre):
                # The delay, cross-level and noise again at that bogie: the first pass's
                # delay took up part of the bogie's misfit (seed 800 record 37: 0.958 of
                # the model's delay at the model's bogie, 0.983 at its own).
                second = self._track_profile(y, start, self._speed(speed_kmh), fs, family,
                                             centre)
                passes.append(self._bank_profile(y, start, speed_kmh, fs, second, centre))
                if self._setting("second_pass_delay") == "profiled" and second[0] != track[0]:
                    # The plain healthy model's delay search can go astray at the new
                    # bogie (seed 801 record 80); the first pass's delay competes, by the
                    # profiled healthy fit (analysis/kalman_second_pass_delay.py).
                    held = self._track_profile(y, start, self._speed(speed_kmh), fs,
                                               family, centre, delay=track[0])
                    alt = self._bank_profile(y, start, speed_kmh, fs, held, centre)
                    if alt[0].ll[0] > passes[-1][0].ll[0]:
                        passes[-1] = alt
        if self._setting("fault_tracks") and self._profiled():
            passes += self._fault_track_passes(y, start, speed_kmh, fs, family, passes)
        return self._combined(passes)

    def _grid_profile(self, y: np.ndarray, start: int, speed_kmh: float, fs: float,
                      family: bool = True) -> _Profile:
        """The bank at every centre of ``GRID_CENTRES``, each with its own track profile,
        then at the healthy bogie's best centre moved by each step of ``GRID_REFINE``;
        every hypothesis keeps its best fit over all passes
        (:mod:`~damperwatch.detectors.healthy_grid`)."""
        v = self._speed(speed_kmh)
        passes = []
        for centre in GRID_CENTRES:
            c = centre if np.any(centre) else None
            track = self._track_profile(y, start, v, fs, family, c)
            passes.append(self._bank_profile(y, start, speed_kmh, fs, track, c))
        _, source = _best_fits([p for p, _ in passes])
        best = passes[source[0]][1].centre  # the healthy bogie's (hypothesis 0) best
        best = np.zeros(4) if best is None else np.asarray(best)
        for step in GRID_REFINE:
            c = best + step
            track = self._track_profile(y, start, v, fs, family, c)
            passes.append(self._bank_profile(y, start, speed_kmh, fs, track, c))
        return self._combined(passes)

    def _combined(self, passes: list) -> _Profile:
        """Each hypothesis's best fit over the bank's passes, with the standard error of
        the best fault's lead over the healthy bogie."""
        out, source = _best_fits([p for p, _ in passes])
        # How much of the best fault's lead over the healthy bogie is chance: the
        # standard error of the summed per-sample log-likelihood differences (Vuong's
        # statistic for non-nested models), from batch means (the differences are
        # correlated over a few filter time constants).
        faults = np.flatnonzero(self.hypothesis_corners_ != "")
        best = int(faults[np.argmax(out.ll[faults])])
        d = (self._sample_ll(passes[source[best]][1], best)
             - self._sample_ll(passes[source[0]][1], 0))
        out.gap_se[...] = _batch_se(d)
        return out

    def _fault_track_passes(self, y: np.ndarray, start: int, speed_kmh: float, fs: float,
                            family: bool, passes: list) -> list:
        """More passes of the bank, each at the track (delay, cross-level, noise) that fits
        one fault best: the best fault so far and its diagonal partner.

        A failed damper and the diagonally opposite one are mirror images under a half
        turn of the bogie: seen from one axle they differ only in which wheelset leads,
        that is in the sign of the front/rear delay's phase.  The delay the healthy model
        picks on a faulty record takes up part of the fault, and at that delay the
        diagonal partner can fit as well as the failed damper (seed 2200: 8 of 14 such
        records right at the true speed's delay).  Every hypothesis then keeps its
        best fit over all passes (:func:`_best_fits`): each is profiled over the same
        family of tracks, the healthy bogie included.
        """
        out, source = _best_fits([p for p, _ in passes])
        faults = np.flatnonzero(self.hypothesis_corners_ != "")
        best = int(faults[np.argmax(out.ll[faults])])
        centre = passes[source[best]][1].centre
        corner = str(self.hypothesis_corners_[best])
        extra = []
        for c in (corner, DIAGONAL[corner]):
            rows = np.flatnonzero(self.hypothesis_corners_ == c)
            h = int(rows[np.argmax(out.ll[rows])])
            damper = self._hypotheses()[h].damper
            track = self._track_profile(y, start, self._speed(speed_kmh), fs, family, centre,
                                        damper=damper)
            extra.append(self._bank_profile(y, start, speed_kmh, fs, track, centre))
        return extra

    def _bank_profile(self, y: np.ndarray, start: int, speed_kmh: float, fs: float,
                      track: tuple[float, float, float],
                      centre: np.ndarray | None) -> tuple[_Profile, _BankPass]:
        """Every hypothesis profiled with the bank built at the bogie ``centre``
        (relative changes of ``COMMON_NUISANCE``; None: the model's): ``theta``
        relative to the model's bogie, and what the per-sample log-likelihoods
        need (``gap_se`` left at 0)."""
        m, n = y.shape[0], y.shape[1] - start
        n_hyp = self.hypothesis_labels_.size
        runs = self._innovations_batch(self._bank_keys(speed_kmh, fs, track, centre), y,
                                       start)
        bank, sens = runs[:n_hyp], runs[n_hyp:]
        out = _Profile(ll=np.empty(n_hyp), theta=np.zeros((n_hyp, _N_REDUCED)),
                       ll_grid=np.empty(n_hyp), theta_grid=np.zeros((n_hyp, _N_REDUCED)),
                       ll_held=np.empty(len(CORNERS)),
                       theta_held=np.zeros((len(CORNERS), _N_REDUCED)), n=n,
                       track=np.array(track), gap_se=np.zeros(()))
        if sens:
            nominal = bank[int(np.flatnonzero(self.hypothesis_corners_ == "")[0])]
            J = np.stack([(s.nu - nominal.nu) / _SENSITIVITY_STEP for s in sens])  # (p, m, n)
            g = np.array([(s.logdet_sum - nominal.logdet_sum) / (n * _SENSITIVITY_STEP)
                          for s in sens])
            p = J.shape[0]
            Jr = J.reshape(p * m, n)
            JJ = (Jr @ Jr.T).reshape(p, m, p, m)
        for h, (run, hyp) in enumerate(zip(bank, self._hypotheses())):
            Si = np.linalg.inv(run.S)
            c = float(np.sum((run.nu @ run.nu.T) * Si))
            if not sens:
                out.ll[h] = out.ll_grid[h] = _profiled_ll(c, run.logdet_sum, n, m)
                if not hyp.corner:
                    out.ll_held[:] = out.ll[h]
                continue
            A = np.einsum("iajb,ab->ij", JJ, Si)
            b = np.einsum("iab,ab->i", (Jr @ run.nu.T).reshape(p, m, m), Si)
            # Classification: the failed damper anywhere in its interval.  Severity curve:
            # the failed damper held at its grid level, and the healthy bogie with each
            # corner held at the bogie's own c_b (the curve's point at 1).
            jobs = [(out.ll, out.theta, h, hyp, tuple(self.hypothesis_intervals_[h]), "")]
            if hyp.corner:
                jobs.append((out.ll_grid, out.theta_grid, h, hyp, (hyp.level, hyp.level), ""))
            else:
                jobs += [(out.ll_held, out.theta_held, k, hyp, (1.0, 1.0), corner)
                         for k, corner in enumerate(CORNERS)]
            for ll, theta, row, hyp_, interval, hold in jobs:
                design = nuisance_design(hyp_, interval, self.tolerance, self.mismatch, hold,
                                         centre)
                At, bt, gt = design.T.T @ A @ design.T, design.T.T @ b, design.T.T @ g
                # One majorise-minimise step of (n m / 2) log q + (n / 2) g' theta, with
                # q(theta) = c + 2 b' theta + theta' A theta (innovations linear in theta).
                r = box_qp(At, bt + gt * c / (2 * m), design.lower, design.upper)
                q = max(c + 2 * bt @ r + r @ At @ r, 1e-12 * c)
                ll[row] = _profiled_ll(q, run.logdet_sum + n * float(gt @ r), n, m)
                theta[row, design.free] = r
        done = _BankPass(bank=bank, J=J if sens else None, g=g if sens else None,
                         centre=centre, theta=out.theta.copy())
        if centre is not None:  # the common terms relative to the model's bogie
            for theta in (out.theta, out.theta_grid, out.theta_held):
                theta[:, _COMMON] = (1.0 + centre) * (1.0 + theta[:, _COMMON]) - 1.0
        return out, done

    def _sample_ll(self, done: _BankPass, h: int) -> np.ndarray:
        """Per-sample log-likelihood of hypothesis ``h`` as profiled in one pass of the bank,
        shape (n,); sums to its LL."""
        run = done.bank[h]
        nu, logdet = run.nu, run.logdet_sum / run.nu.shape[1]
        if done.J is not None:
            design = nuisance_design(self._hypotheses()[h], _interval(self, h), self.tolerance,
                                     self.mismatch, centre=done.centre)
            direction = design.T @ done.theta[h, design.free]
            nu = nu + np.tensordot(direction, done.J, axes=1)
            logdet += float(done.g @ direction)
        m, n = nu.shape
        q = np.einsum("an,ab,bn->n", nu, np.linalg.inv(run.S), nu)
        alpha = max(q.sum() / (n * m), 1e-300)
        return -0.5 * (m * math.log(2 * math.pi * alpha) + logdet + q / alpha)

    def _scan(self, records: Sequence[Record], family: bool = True) -> _Profile:
        from threadpoolctl import threadpool_limits

        # Small matrices: threaded BLAS only adds overhead (4x slower on 2 busy cores).
        with threadpool_limits(limits=1, user_api="blas"):
            out = [self._record_profile(r, family) for r in records]
            if family and self._grid():
                out = [self._record_profile(r, family, grid=True)
                       if in_grid_gate(self._profile_statistic(o)) else o
                       for r, o in zip(records, out)]
        return _Profile(*(np.stack([getattr(o, f) for o in out]) for f in _Profile.__annotations__))

    def nuisance_estimates(self, records: Sequence[Record]) -> np.ndarray:
        """The profiled nuisance of every hypothesis: how the bogie differs from the model.

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.

        Returns
        -------
        ndarray, shape (n_records, n_hypotheses, len(REDUCED_NUISANCE))
            Relative changes, in the order of ``REDUCED_NUISANCE``: the bogie's
            common c_b change, each corner's damping change, the common k_b
            change, each corner's stiffness change, m_b, J_btheta, and the
            failed damper's offset from its grid level (fraction of c_b).  Zero
            where a hypothesis holds a parameter fixed.

        Notes
        -----
        Estimated at the model's cross-level and sensor-noise intensities (the
        delay still profiled): the track family of the decision
        (``profile_track``) would take up part of a bogie change in the sensor
        noise (c_b 8 % up read as 11 % with it, 6-7 % without).
        """
        check_is_fitted(self)
        return self._scan(check_records(records, self.points_), family=False).theta

    def log_likelihood(self, records: Sequence[Record]) -> np.ndarray:
        """Innovation log-likelihood of each hypothesis, profiled over the nuisance.

        Parameters
        ----------
        records : sequence of Record
            Records with ``speed_kmh`` set and the points the detector uses.

        Returns
        -------
        ndarray, shape (n_records, n_hypotheses)
            Hypotheses in the order of ``hypothesis_labels_`` / ``hypothesis_levels_``.
        """
        return self._scored(records).details.ll

    def decision_margin(self, records: Sequence[Record]) -> np.ndarray:
        """The margin each record's :meth:`decision_statistic` must exceed.

        ``margin_``; with ``speed_margin``, for a point set with a tabled speed
        margin and no margin given or learned (``margin_curve_``,
        :mod:`~damperwatch.detectors.speed_margins`), that margin at the
        record's speed (the mean of its ``speed_trace`` after the lead-in when
        it has one).

        Parameters
        ----------
        records : sequence of Record

        Returns
        -------
        ndarray, shape (n_records,)
            Log-likelihood per sample.
        """
        check_is_fitted(self)
        curve: SpeedMargin | None = getattr(self, "margin_curve_", None)
        if curve is None:
            return np.full(len(records), self.margin_)
        return curve(np.array([_mean_speed(r) for r in records]))

    def _threshold_gap(self, prof: _Profile, records: Sequence[Record]) -> np.ndarray:
        """Per-sample lead the best fault needs over the healthy bogie, per record.

        :meth:`decision_margin` plus ``gap_sigmas`` standard errors of the lead:
        a record's chance lead falls as 1 / sqrt(n) and grows with how many
        hypotheses compete, whatever the points, the speed and the record length.
        """
        return self.decision_margin(records) + self.gap_sigmas * prof.gap_se / prof.n

    def _class_ll(self, ll: np.ndarray) -> np.ndarray:
        """Best log-likelihood of each class, shape (n_records, 5) over ``LABELS``."""
        return np.column_stack([ll[:, self.hypothesis_labels_ == lab].max(axis=1)
                                for lab in LABELS])

    def _evidence(self, records: list[Record]) -> Evidence:
        """One pass of the bank over the records: class scores and severities.

        Class scores are a softmax of each class's best profiled log-likelihood
        per sample, at ``temperature``, with ``margin_`` added to "none".  Not a
        Bayesian posterior: a 2 km record's likelihood is so sharp (differences
        of thousands between hypotheses) and the model never exact, so the
        evidence is tempered per sample and calibrated by the margin instead.
        """
        prof = self._scan(records)
        logit = self._class_ll(prof.ll) / (prof.n[:, None] * self.temperature)
        logit[:, 0] += self._threshold_gap(prof, records) / self.temperature
        logit -= logit.max(axis=1, keepdims=True)
        classes = np.exp(logit)
        classes /= classes.sum(axis=1, keepdims=True)
        return Evidence(classes, lambda labels: self._severity(prof, labels), prof)

    def _severity(self, prof: _Profile, labels: list[str]) -> np.ndarray:
        """Remaining damping of the damper in ``labels``, as a fraction of the bogie's own c_b.

        The vertex of a parabola through the profiled log-likelihoods of that
        damper's grid levels (the failed damper held at each level, the healthy
        bogie with that corner held at 1), levels being fractions of the bogie's
        own c_b (``(level + delta) (1 + g_d)``): a bogie whose dampers all sit
        above or below the model's c_b is measured against its own.  In [0, 1].
        """
        out = np.ones(len(labels))
        for i, lab in enumerate(labels):
            if lab == "none":
                continue
            idx = np.flatnonzero(self.hypothesis_labels_ == lab)
            out[i] = parabola_vertex(np.append(self.hypothesis_levels_[idx], 1.0),
                                     np.append(prof.ll_grid[i, idx],
                                               prof.ll_held[i, CORNERS.index(lab)]))
        return np.clip(out, 0.0, 1.0)
