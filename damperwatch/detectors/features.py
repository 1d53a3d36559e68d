"""Features of a record for the classifiers: levels, ratios, bands, correlations.

Every feature is computed from one cross-spectral matrix per record, the
Welch estimate ``S_pq(f) = E[X_p(f) X_q(f)^*]`` of the chosen points over the
analysis band (default 0.5-20 Hz; the track excites the frame at ``V / lambda``
with wavelengths of 3-120 m, at most 15 Hz at 160 km/h, and the out-of-band
rest is sensor noise).  The groups, and why they are there:

``rms_ratio``
    ``log RMS_p`` minus the mean over the points.  The model is linear, so
    every RMS scales with the track's sigma, which is unknown on a real line;
    ratios do not.  A failed damper raises the RMS most at its own corner and
    at the diagonally opposite one (paper, section 4).
``band``
    ``log`` of the band RMS over the total RMS per point, in bands around the
    frame bounce (4.8 Hz), roll (6.8 Hz) and pitch (7.5 Hz) modes, below and
    above: losing damping sharpens the resonance of the modes it damps.
``xcorr``
    Normalised cross-correlation between every pair of points at lags
    ``-tau, 0, +tau`` with ``tau = 2 a_b / V`` the wheelbase delay: the rear
    wheelset repeats the front one's input ``tau`` later (paper's ref. 8,
    Dumitriu 2019, detects damper faults from the cross-correlation of bogie
    accelerations front/rear and side/side).
``coherency``
    Real and imaginary part of the band-averaged coherency
    ``S_pq / sqrt(S_pp S_qq)`` of every pair, per band: the in-phase and
    quadrature coupling between points.  Used when the four corners are not
    all measured (otherwise ``modal`` holds the same information, less noisy).
``modal`` (needs the four corners B11, B12, B21, B22)
    The frame's rigid-body motions, bounce ``(a11 + a12 + a21 + a22) / 4``,
    pitch ``(a11 + a12 - a21 - a22) / 4`` and roll ``(-a11 + a12 - a21 + a22) / 4``:
    log RMS of pitch and roll over bounce, the band RMS of each over its RMS,
    and the coherency (real, imaginary, per band and over the whole band) of
    roll with bounce, roll with pitch and pitch with bounce.  A healthy bogie rolls
    too (cross-level, tolerances), but that roll is nearly uncorrelated with
    bounce and pitch; a damper lost at corner jk couples them, with the sign
    of the roll-bounce coupling set by the side k and that of roll-pitch by
    the product of the wheelset and side signs: together they name the corner.
``spectral``
    Spectral centroid [Hz] per point over the analysis band.
``speed``
    Running speed [km/h]: every other feature depends on it.
``level`` (off by default)
    Absolute ``log10 RMS`` per point.  Confounded with the unknown track
    quality; useful only when the line's sigma is known and fixed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Iterator, Sequence

import numpy as np
import scipy.signal
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted

from damperwatch.detectors.base import check_records
from damperwatch.exceptions import InputDataError, ParameterError, SamplingRateError
from damperwatch.records import Record
from damperwatch.simulators.dofs import CORNERS, POINTS

__all__ = [
    "ALL_GROUPS",
    "CORNER_POINTS",
    "DEFAULT_BANDS",
    "DEFAULT_GROUPS",
    "RecordFeatures",
    "cross_spectra",
    "resolve_groups",
]

#: Frequency bands [Hz]: two below the frame modes, 1 Hz bands around the
#: bounce (4.8 Hz), roll (6.8 Hz) and pitch (7.5 Hz) modes, two above, up to the
#: end of the track excitation at 160 km/h (V / 3 m = 14.8 Hz) and some margin.
#: Their union is the analysis band.
DEFAULT_BANDS: tuple[tuple[float, float], ...] = (
    (0.5, 2.0), (2.0, 3.5), (3.5, 4.5), (4.5, 5.5), (5.5, 6.5), (6.5, 7.5), (7.5, 9.0),
    (9.0, 12.0), (12.0, 20.0),
)
#: Every feature group, in the column order of the feature matrix.
ALL_GROUPS: tuple[str, ...] = ("rms_ratio", "band", "xcorr", "coherency", "modal", "spectral",
                               "speed", "level")
#: Groups used by ``groups="auto"``: with the four corners measured, ``modal``
#: replaces ``coherency`` (the frame is rigid, so its three motions carry all the
#: cross-spectral information of the four points, with less noise); with
#: fewer points, ``coherency`` between the pairs.
DEFAULT_GROUPS: tuple[str, ...] = ("rms_ratio", "band", "xcorr", "coherency", "modal",
                                   "spectral", "speed")
#: The frame points above the four corners, in ``CORNERS`` order.
CORNER_POINTS: tuple[str, ...] = tuple(f"B{c}" for c in CORNERS)

# Rigid-body motions of the frame from the four corner points (rows: bounce,
# pitch, roll), with pitch positive when the leading end rises and roll when
# side 2 rises (docs/conventions.md).  Scale does not matter: only ratios and
# coherencies of these are used.
_MODES = ("bounce", "pitch", "roll")
_MODE_PAIRS = [(2, 0), (2, 1), (1, 0)]
_MODE_PAIRS_NAMES = [(_MODES[a], _MODES[b]) for a, b in _MODE_PAIRS]
_MODAL = np.array([[1.0, 1.0, 1.0, 1.0], [1.0, 1.0, -1.0, -1.0], [-1.0, 1.0, -1.0, 1.0]]) / 4


def resolve_groups(groups: str | Sequence[str], points: Sequence[str]) -> tuple[str, ...]:
    """The feature groups ``groups`` stands for, given the measured ``points``.

    ``"auto"`` is ``DEFAULT_GROUPS`` with ``modal`` instead of ``coherency``
    when all four corners are among ``points``, and without ``modal`` otherwise.

    Parameters
    ----------
    groups : str or sequence of str
        ``"auto"`` or names from ``ALL_GROUPS``.
    points : sequence of str
        Measured points, names from ``POINTS`` (e.g. ``"B"``, ``"B11"``).

    Raises
    ------
    ParameterError
        Unknown group, or ``modal`` asked for without the four corners.
    """
    has_corners = all(p in points for p in CORNER_POINTS)
    if isinstance(groups, str):
        if groups != "auto":
            raise ParameterError(f"groups must be 'auto' or a list of {list(ALL_GROUPS)}, "
                                 f"got {groups!r}")
        drop = "coherency" if has_corners else "modal"
        return tuple(g for g in DEFAULT_GROUPS if g != drop)
    groups = tuple(groups)
    unknown = [g for g in groups if g not in ALL_GROUPS]
    if unknown or not groups:
        raise ParameterError(f"unknown feature group(s) {unknown or '(none given)'}; "
                             f"choose from {list(ALL_GROUPS)}")
    if "modal" in groups and not has_corners:
        raise ParameterError("feature group 'modal' needs the four corner points "
                             f"{', '.join(CORNER_POINTS)}; the points are {', '.join(points)}")
    return tuple(g for g in ALL_GROUPS if g in groups)


def _check_points(points: Sequence[str]) -> tuple[str, ...]:
    if isinstance(points, str):
        points = tuple(p.strip() for p in points.split(","))
    points = tuple(points)
    unknown = [p for p in points if p not in POINTS]
    if unknown or not points:
        raise ParameterError(f"unknown point(s) {unknown or '(none given)'}; choose from "
                             f"{', '.join(POINTS)}")
    if len(set(points)) != len(points):
        raise ParameterError(f"duplicate points in {list(points)}")
    return points


def cross_spectra(record: Record, points: Sequence[str], segment_s: float = 4.0,
                  band: tuple[float, float] = (0.5, 20.0)) -> tuple[np.ndarray, np.ndarray]:
    """Welch cross-spectral matrix of the analysed part of a record over a band.

    Parameters
    ----------
    record : Record
    points : sequence of str
        Channels to use, in this order (n of them).
    segment_s : float
        Welch segment length [s] (Hann window, 50 % overlap).
    band : (float, float)
        Frequencies kept [Hz].

    Returns
    -------
    freqs : ndarray, shape (n_f,)
        [Hz].
    S : ndarray, shape (n, n, n_f), complex
        ``S[p, q, f] = E[X_p X_q^*]``, one-sided density [(m/s^2)^2 / Hz]:
        ``sum_f S[p, p, f] df`` is the variance of point p within the band.

    Raises
    ------
    InputDataError
        If the analysed part is shorter than two segments.
    SamplingRateError
        If the Nyquist frequency is below the top of the band.
    """
    fs = record.fs
    if fs / 2 < band[1]:
        raise SamplingRateError(
            f"sampling rate {fs:g} Hz is too low for features up to {band[1]:g} Hz; "
            f"resample to at least {2 * band[1]:g} Hz"
        )
    x = np.stack([record.analysed()[record.channels.index(p)] for p in points]).astype(float)
    nperseg = round(segment_s * fs)
    if x.shape[1] < 2 * nperseg:
        raise InputDataError(
            f"record is too short for the features: {x.shape[1] / fs:.1f} s after the lead-in, "
            f"at least {2 * segment_s:g} s needed (two {segment_s:g} s Welch segments)"
        )
    freqs, _, Z = scipy.signal.stft(x, fs=fs, window="hann", nperseg=nperseg,
                                    noverlap=nperseg // 2, detrend="constant",
                                    return_onesided=True, boundary=None, padded=False)
    keep = (freqs >= band[0]) & (freqs <= band[1])
    Z = Z[:, keep, :]
    # stft scales by 1/sum(window); rescale to a one-sided density.
    window = scipy.signal.get_window("hann", nperseg)
    scale = 2.0 * window.sum() ** 2 / (fs * np.sum(window**2))
    S = np.einsum("pfs,qfs->pqf", Z, Z.conj()) * (scale / Z.shape[2])
    return freqs[keep], S


class RecordFeatures(TransformerMixin, BaseEstimator):
    """Records -> feature matrix (scale-invariant by default); see the module text.

    Parameters
    ----------
    points : sequence of str or str
        Measured points to use (subset of B, B11, B12, B21, B22), or a
        comma-separated string.  Default: the four corners.
    groups : "auto" or sequence of str
        Feature groups (``ALL_GROUPS``); ``"auto"``: see :func:`resolve_groups`.
    bands : sequence of (float, float)
        Contiguous frequency bands [Hz]; their union is the analysis band.
    segment_s : float
        Welch segment length [s]: frequency resolution ``1 / segment_s``.
    wheelbase : float
        Distance between the wheelsets ``2 a_b`` [m], for the wheelbase delay
        ``tau = wheelbase / V`` of the cross-correlation.

    Attributes
    ----------
    points_ : tuple of str
    groups_ : tuple of str
    feature_names_ : ndarray of str, shape (n_features,)
    n_features_out_ : int
    speed_column_ : int or None
        Column of ``speed_kmh`` in the output (None without the ``speed`` group).
    """

    def __init__(self, points: Sequence[str] | str = CORNER_POINTS,
                 groups: str | Sequence[str] = "auto",
                 bands: Sequence[tuple[float, float]] = DEFAULT_BANDS, segment_s: float = 4.0,
                 wheelbase: float = 2.5) -> None:
        self.points = points
        self.groups = groups
        self.bands = bands
        self.segment_s = segment_s
        self.wheelbase = wheelbase

    # Validation -----------------------------------------------------------------------

    def _validated(self) -> tuple[tuple[str, ...], tuple[str, ...], np.ndarray]:
        points = _check_points(self.points)
        groups = resolve_groups(self.groups, points)
        try:
            bands = np.asarray(self.bands, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"bands must be a list of (low, high) in Hz, got "
                                 f"{self.bands!r}") from None
        if (bands.ndim != 2 or bands.shape[1] != 2 or not np.all(np.isfinite(bands))
                or np.any(bands[:, 0] < 0) or np.any(bands[:, 1] <= bands[:, 0])
                or np.any(bands[1:, 0] != bands[:-1, 1])):
            raise ParameterError(f"bands must be contiguous (low, high) pairs in Hz with "
                                 f"0 <= low < high, got {self.bands!r}")
        for name in ("segment_s", "wheelbase"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be a positive number, got {value!r}")
        if 1.0 / self.segment_s > np.min(np.diff(bands, axis=1)) / 2:
            raise ParameterError(
                f"segment_s = {self.segment_s:g} s resolves {1 / self.segment_s:g} Hz, too "
                "coarse for the narrowest band; lengthen the segment or widen the band"
            )
        return points, groups, bands

    def _names(self, points, groups, bands) -> list[str]:
        pairs = [(p, q) for i, p in enumerate(points) for q in points[i + 1:]]
        band_names = [f"{lo:g}-{hi:g}Hz" for lo, hi in bands]
        names: list[str] = []
        for group in groups:
            if group == "rms_ratio" and len(points) > 1:
                names += [f"rms_ratio[{p}]" for p in points]
            elif group == "band":
                names += [f"band[{p},{b}]" for p in points for b in band_names]
            elif group == "xcorr":
                names += [f"xcorr[{p},{q},{lag}]" for p, q in pairs
                          for lag in ("-tau", "0", "+tau")]
            elif group == "coherency":
                names += [f"coherency_{part}[{p},{q},{b}]" for p, q in pairs
                          for b in band_names for part in ("re", "im")]
            elif group == "modal":
                names += ["modal_ratio[pitch/bounce]", "modal_ratio[roll/bounce]"]
                names += [f"modal_band[{m},{b}]" for m in _MODES for b in band_names]
                names += [f"modal_coherency_{part}[{a}-{b},{band}]" for a, b in _MODE_PAIRS_NAMES
                          for band in [*band_names, "all"] for part in ("re", "im")]
            elif group == "spectral":
                names += [f"centroid[{p}]" for p in points]
            elif group == "speed":
                names.append("speed_kmh")
            elif group == "level":
                names += [f"log10_rms[{p}]" for p in points]
        return names

    # Fitting and transforming ---------------------------------------------------------

    def fit(self, records: Iterable[Record] | None = None, y=None) -> RecordFeatures:
        """Validate the parameters; returns ``self``.

        The features are computed record by record with no learned state, so
        the records are not read here (they are checked in :meth:`transform`).

        Parameters
        ----------
        records : ignored
        y : ignored
        """
        points, groups, bands = self._validated()
        self.points_, self.groups_ = points, groups
        self.feature_names_ = np.asarray(self._names(points, groups, bands), dtype=object)
        self.n_features_out_ = len(self.feature_names_)
        names = list(self.feature_names_)
        self.speed_column_ = names.index("speed_kmh") if "speed_kmh" in names else None
        return self

    def get_feature_names_out(self, input_features=None) -> np.ndarray:
        """Names of the output columns, shape (n_features,).

        Parameters
        ----------
        input_features : None
            Ignored (the inputs are records, not columns); present for scikit-learn
            compatibility.
        """
        check_is_fitted(self)
        return self.feature_names_.copy()

    def transform(self, records: Iterable[Record]) -> np.ndarray:
        """Feature matrix of the records.

        Parameters
        ----------
        records : iterable of Record
            Each with the fitted ``points`` and a speed; read one at a time, so
            a lazy iterator (``Dataset.records()``) keeps memory flat.

        Returns
        -------
        ndarray, shape (n_records, n_features)

        Raises
        ------
        InputDataError
            A record lacks a point (named) or its speed, or is too short.
        """
        check_is_fitted(self)
        return np.vstack([row for _, row in self.iter_transform(records)])

    def iter_transform(self, records: Iterable[Record]) -> Iterator[tuple[Record, np.ndarray]]:
        """Yield ``(record, feature row)`` one record at a time (rows shape (n_features,)).

        Parameters
        ----------
        records : Record or iterable of Record
            Records with the fitted points and a speed; accelerations in m/s^2, shape
            (n_channels, n_samples).
        """
        check_is_fitted(self)
        if isinstance(records, Record):
            records = [records]
        bands = np.asarray(self.bands, dtype=float)
        n = 0
        for i, rec in enumerate(records):
            try:
                check_records([rec], self.points_, need_speed=True)
                row = self._one(rec, bands)
            except (InputDataError, SamplingRateError) as exc:
                text = str(exc)
                text = (re.sub(r"^record 0\b", f"record {i}", text) if text.startswith("record 0")
                        else f"record {i}: {text}")
                raise type(exc)(text) from None
            n += 1
            yield rec, row
        if n == 0:
            raise InputDataError("no records given to the detector")

    def _one(self, rec: Record, bands: np.ndarray) -> np.ndarray:
        points = self.points_
        n = len(points)
        freqs, S = cross_spectra(rec, points, self.segment_s, (bands[0, 0], bands[-1, 1]))
        df = freqs[1] - freqs[0]
        # Bands are [low, high), the last one [low, high]: together the analysis band.
        in_band = [(freqs >= lo) & ((freqs < hi) | (k == len(bands) - 1) & (freqs <= hi))
                   for k, (lo, hi) in enumerate(bands)]
        var = S[np.arange(n), np.arange(n)].real.sum(axis=1) * df
        if not np.all(var > 0):
            raise InputDataError("a record has zero acceleration at some point over the "
                                 "analysis band; check the sensor channels")
        norm = np.sqrt(np.outer(var, var))
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        tau = self.wheelbase / (rec.speed_kmh / 3.6)
        out: list[np.ndarray | list[float]] = []
        for group in self.groups_:
            if group == "rms_ratio" and n > 1:
                log_rms = 0.5 * np.log(var)
                out.append(log_rms - log_rms.mean())
            elif group == "band":
                band_var = np.stack([S[np.arange(n), np.arange(n)][:, m].real.sum(axis=1) * df
                                     for m in in_band], axis=1)
                out.append(0.5 * np.log(np.maximum(band_var, 1e-300) / var[:, None]).ravel())
            elif group == "xcorr":
                # R_pq(lag) = E[x_p(t) x_q(t + lag)] = integral of S_pq e^{-i 2 pi f lag} df
                # (one-sided density of real signals: the real part).
                phase = np.exp(-2j * np.pi * np.outer([-tau, 0.0, tau], freqs))
                out.append([float((S[i, j] * ph).real.sum() * df / norm[i, j])
                            for i, j in pairs for ph in phase])
            elif group == "coherency":
                out.append(_band_coherency(S, pairs, in_band).ravel())
            elif group == "modal":
                idx = [points.index(p) for p in CORNER_POINTS]
                Sm = np.einsum("ap,pqf,bq->abf", _MODAL, S[np.ix_(idx, idx)], _MODAL)
                power = Sm[np.arange(3), np.arange(3)].real
                mvar = np.maximum(power.sum(axis=1), 1e-300)
                out.append(0.5 * np.log(mvar[1:] / mvar[0]))
                band_var = np.stack([power[:, m].sum(axis=1) for m in in_band], axis=1)
                out.append(0.5 * np.log(np.maximum(band_var, 1e-300) / mvar[:, None]).ravel())
                masks = [*in_band, np.ones_like(freqs, dtype=bool)]
                out.append(_band_coherency(Sm, _MODE_PAIRS, masks).ravel())
            elif group == "spectral":
                power = S[np.arange(n), np.arange(n)].real
                out.append(power @ freqs / power.sum(axis=1))
            elif group == "speed":
                out.append([float(rec.speed_kmh)])
            elif group == "level":
                out.append(0.5 * np.log10(var))
        return np.concatenate([np.asarray(o, dtype=float).ravel() for o in out])


def _band_coherency(S: np.ndarray, pairs: list[tuple[int, int]],
                    masks: list[np.ndarray]) -> np.ndarray:
    """Band-averaged coherency ``sum S_pq / sqrt(sum S_pp sum S_qq)``, (re, im) per pair
    and band: shape (n_pairs, n_bands, 2)."""
    out = np.empty((len(pairs), len(masks), 2))
    for k, (i, j) in enumerate(pairs):
        for m, mask in enumerate(masks):
            sij = S[i, j, mask].sum()
            denom = math.sqrt(max(S[i, i, mask].real.sum() * S[j, j, mask].real.sum(), 1e-300))
            out[k, m] = sij.real / denom, sij.imag / denom
    return out
