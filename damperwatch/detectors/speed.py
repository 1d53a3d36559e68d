"""The running speed from the record itself: the front-rear delay ``2 a_b / V``.

The rear wheelset runs over the front wheelset's track a wheelbase later, so
the rear input is the front input delayed by ``tau = 2 a_b / V``.  The frame
points do not show the two inputs apart (the rigid frame mixes them), so the
inputs are first recovered from the frame's bounce and pitch, with the frame's
own equations of motion (frame on its primary suspension; the wheelsets follow
the rail up to their own modes near 60 Hz, far above the track band).  In the
frequency domain, for the frame's bounce ``z`` and pitch ``theta``::

    (-m_b w^2 + 4 (k_b + i w c_b)) z           = 2 (k_b + i w c_b) (u_1 + u_2)
    (-J_btheta w^2 + 4 a_b^2 (k_b + i w c_b)) theta = 2 a_b (k_b + i w c_b) (u_1 - u_2)

with the front and rear points' mean accelerations ``f = z'' + a_b theta''`` and
``r = z'' - a_b theta''`` (the mean over both sides cancels the roll).  Applied
to accelerations these inverse filters give ``u_1''`` and ``u_2''`` directly
(no integration).  Then ``u_2'' = u_1''`` delayed by ``tau``: the generalised
cross-correlation of the two, with the maximum-likelihood (Hannan-Thomson)
weighting ``gamma^2 / ((1 - gamma^2) |C|)`` of their Welch cross-spectrum
``C``, peaks at ``tau``.  The weighting keeps only the frequencies where the
two inputs are coherent, i.e. the track-driven band, whatever the speed; no
band has to be chosen.

Ambiguities.  A mismatch between the filters and the real bogie (parameters
off, a failed damper) leaks the front input into the rear estimate and back,
which adds smaller correlation peaks at lags 0 and ``-tau``: they lie outside
the searched lags (speeds 20-250 km/h, lags 36-450 ms) or far below the true
peak.  Side lobes of the main peak are at about one period of the band's centre
frequency; the search takes the highest peak, and :attr:`SpeedEstimate.peak_ratio`
reports how much it stands above the highest other local maximum (an estimate
with a ratio near 1 is ambiguous).  A given speed is refined within +/-5 %,
where only the main lobe lies.

Each input's power gets a floor 30 dB under its peak before the coherence is
formed, and frequencies above 30 Hz are left out (the wheelsets no longer follow
the rail near their modes on the track, about 60 Hz).

The uncertainty is the Cramer-Rao bound of the delay for the measured
coherence (Carter 1987), ``var(tau) = 1 / (2 T sum_f (2 pi f)^2 gamma^2 /
(1 - gamma^2) df)``, converted to speed (``dV = V dtau / tau``), plus the
search grid's half step, combined in quadrature with a 1 % systematic term
(:data:`SYSTEMATIC`: the filters' mismatch with the real bogie and the sensor
noise common to both recovered inputs, which the bound does not see) and, with
all four corner points, with half the difference between the speeds of the two
sides taken alone.  A failed damper breaks the four-equal-corners assumption of
the filters and biases the estimate (by up to 15 % at 0 of c_b, see
``docs/evaluation.md``); the sides often disagree then and the uncertainty
grows, but not always (a failed rear damper can bias both sides alike): with no
speed given, an estimate on a bogie with a badly failed damper can be off by
more than its uncertainty.  Given the failed damper (``dampers=``, e.g. a
detector's verdict; ``springs=`` likewise), the filters are those of that bogie
(:func:`_corner_inputs`: every corner's own spring and damper in the frame's
bounce and pitch equations), which removes most of that bias; ``damperwatch
score`` reads the delay again so once it has a verdict.  A given speed bounds the
estimate to its window.  It does not include the half wheelbase's own error:
``a_b`` is taken from ``params`` (a 1 % error in ``a_b`` is a 1 % error in V).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.signal

from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators.dofs import CORNERS
from damperwatch.simulators.parameters import BogieParameters
from damperwatch.simulators.sinusoids import cosine_sum

__all__ = ["CORNER_POINTS", "FRONT_POINTS", "REAR_POINTS", "SEARCH_KMH", "SpeedEstimate",
           "estimate_speed"]

#: Frame points above the front (leading) and the rear wheelset.
FRONT_POINTS: tuple[str, ...] = ("B11", "B12")
REAR_POINTS: tuple[str, ...] = ("B21", "B22")
#: The four corner points, in corner order (11, 12, 21, 22).
CORNER_POINTS: tuple[str, ...] = ("B11", "B12", "B21", "B22")
#: Speeds [km/h] searched when none is given.
SEARCH_KMH: tuple[float, float] = (20.0, 250.0)
#: Welch segment length [s] (the longest delay searched, 0.45 s, is a small part of it).
SEGMENT_S = 8.0
#: Lag grid points over the searched range (sub-sample: the correlation is evaluated
#: from the cross-spectrum at any lag, not only at multiples of 1 / fs).
N_LAGS = 4000
#: Largest coherence used in the weighting (a perfectly coherent bin would get an
#: infinite weight).
MAX_COHERENCE = 0.99
#: The lags searched around a given speed span +/- WINDOW * refine of it.
WINDOW = 1.25
#: Power floor, relative to each input's spectral peak (-30 dB), added before the coherence.
POWER_FLOOR = 1e-3
#: Highest frequency used [Hz]: well below the wheelsets' modes on the track (about
#: 60 Hz), so the wheelsets follow the rail, and above the track band at 250 km/h
#: for the 3 m shortest wavelength (23 Hz).
MAX_FREQUENCY = 30.0
#: Systematic relative error added (in quadrature) to the statistical one: the inverse
#: filters are never the real bogie's, and the sensor noise is common to both recovered
#: inputs (a pull towards lag 0).  1 %: the errors measured on a healthy bogie 5 % off
#: the model (docs/evaluation.md, "Speed from the data") stay within it.
SYSTEMATIC = 0.01


@dataclass(frozen=True)
class SpeedEstimate:
    """A running speed and where it came from.

    Attributes
    ----------
    speed_kmh : float
        The speed to use [km/h].
    uncertainty_kmh : float
        One standard deviation of ``speed_kmh`` [km/h] (from the data's
        coherence; for a given speed the data could not check, 5 % of it).
    from_data : bool
        True if ``speed_kmh`` was measured from the front-rear delay; False if
        it is the given speed, unchecked.
    given_kmh : float or None
        The speed that was given, if any [km/h].
    peak_ratio : float
        Height of the chosen correlation peak over the highest other local
        maximum in the searched range (>= 1; NaN if not from the data).
    reason : str
        Why the data did not give the speed (empty if it did).
    sides_kmh : (float, float) or None
        With all four corner points: the speed from each side alone (B11-B21,
        B12-B22) [km/h].  Half their difference is part of ``uncertainty_kmh``:
        on a bogie with a failed damper the two part (the frame's inverse
        filters assume four equal corners), and the uncertainty says so.
    """

    speed_kmh: float
    uncertainty_kmh: float
    from_data: bool
    given_kmh: float | None = None
    peak_ratio: float = math.nan
    reason: str = ""
    sides_kmh: tuple[float, float] | None = None

    @property
    def relative_difference(self) -> float:
        """``speed_kmh / given_kmh - 1`` (NaN without a given speed)."""
        if self.given_kmh is None:
            return math.nan
        return self.speed_kmh / self.given_kmh - 1.0


def _inputs(record: Record, params: BogieParameters, nperseg: int,
            corners: tuple[np.ndarray, np.ndarray] | None = None):
    """Cross-spectrum and coherence of the recovered front and rear inputs (accelerations).

    ``corners`` = (damping, stiffness) fractions of ``c_b`` and ``k_b`` per corner in
    ``CORNER_POINTS`` order, shape (4,) each: the per-corner inverse filters
    (:func:`_corner_inputs`, all four corner points needed).  None: four equal corners.
    """
    x = np.asarray(record.analysed(), dtype=float)
    channels = list(record.channels)
    n = x.shape[1]
    w = 2.0 * np.pi * np.fft.rfftfreq(n, 1.0 / record.fs)
    p = params
    if corners is not None:
        u1, u2 = _corner_inputs([x[channels.index(c)] for c in CORNER_POINTS], w, p, *corners)
    else:
        front = np.mean([x[channels.index(q)] for q in FRONT_POINTS if q in channels], axis=0)
        rear = np.mean([x[channels.index(q)] for q in REAR_POINTS if q in channels], axis=0)
        bounce, pitch_a = 0.5 * (front + rear), 0.5 * (front - rear)  # z'', a_b theta''
        spring = p.k_b + 1j * w * p.c_b
        to_sum = (-p.m_b * w**2 + 4.0 * spring) / (2.0 * spring)          # (u1 + u2)'' / z''
        to_diff = (-p.J_btheta * w**2 + 4.0 * p.a_b**2 * spring) / (2.0 * p.a_b**2 * spring)
        u_sum = np.fft.irfft(np.fft.rfft(bounce) * to_sum, n)
        u_diff = np.fft.irfft(np.fft.rfft(pitch_a) * to_diff, n)  # (u1 - u2)'' from a_b theta''
        u1, u2 = 0.5 * (u_sum + u_diff), 0.5 * (u_sum - u_diff)
    kw = dict(fs=record.fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
              detrend="constant")
    f, c12 = scipy.signal.csd(u1, u2, **kw)                   # E[conj(U1) U2]
    _, p11 = scipy.signal.welch(u1, **kw)
    _, p22 = scipy.signal.welch(u2, **kw)
    # A noise floor 30 dB under each input's peak: bins with no track content (whose
    # spectral leakage is coherent, not informative) get no weight, noise or not.
    p11 = p11 + POWER_FLOOR * p11.max()
    p22 = p22 + POWER_FLOOR * p22.max()
    coh = np.abs(c12) ** 2 / np.maximum(p11 * p22, np.finfo(float).tiny)
    coh[f > MAX_FREQUENCY] = 0.0
    return f, c12, np.clip(coh, 0.0, MAX_COHERENCE), n / record.fs


def _corner_inputs(points: list[np.ndarray], w: np.ndarray, p: BogieParameters,
                   damping: np.ndarray, stiffness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The front and rear wheelsets' input accelerations from the four corner points,
    with each corner's own primary spring and damper.

    The frame's bounce and pitch equations, with the corner displacements ``z_c``
    measured (the points lie above the springs) and dynamic stiffness
    ``D_c = s_c k_b + i w d_c c_b``::

        -m_b w^2 z  = sum_c D_c (u_c - z_c)
        -J w^2 theta = sum_c (+/-a_b) D_c (u_c - z_c)      (+ front, - rear)

    with both wheels of a wheelset on the same input (the cross-level, the
    difference between the rails, is the roll's and is left out: it leaks only
    through the difference of the two corners of an axle).  In accelerations, with
    ``F = D_11 + D_12`` and ``R = D_21 + D_22``::

        F u_1'' + R u_2'' = sum_c D_c z_c'' - m_b w^2 z''                  (= b)
        F u_1'' - R u_2'' = sum_c (+/-1) D_c z_c'' - J w^2 theta'' / a_b    (= q)

    so ``u_1'' = (b + q) / 2F`` and ``u_2'' = (b - q) / 2R``; four equal corners give
    the symmetric filters of :func:`_inputs`.

    Parameters
    ----------
    points : list of ndarray
        Accelerations [m/s^2] at B11, B12, B21, B22, each shape (n,).
    w : ndarray
        Angular frequencies [rad/s] of ``rfft`` of length n.
    p : BogieParameters
    damping, stiffness : ndarray
        Per-corner fractions of ``c_b`` and ``k_b``, shape (4,), corner order.

    Returns
    -------
    u1, u2 : ndarray
        Front and rear input accelerations [m/s^2], shape (n,).
    """
    n = points[0].size
    spectra = [np.fft.rfft(a) for a in points]
    dyn = [s * p.k_b + 1j * w * d * p.c_b for d, s in zip(damping, stiffness)]
    sign = (1.0, 1.0, -1.0, -1.0)
    bounce = 0.25 * sum(spectra)                                    # z''
    pitch = 0.5 * (spectra[0] + spectra[1] - spectra[2] - spectra[3]) / (2.0 * p.a_b)
    b = sum(d * a for d, a in zip(dyn, spectra)) - p.m_b * w**2 * bounce
    q = sum(s * d * a for s, d, a in zip(sign, dyn, spectra)) - p.J_btheta * w**2 * pitch / p.a_b
    front, rear = dyn[0] + dyn[1], dyn[2] + dyn[3]
    return np.fft.irfft((b + q) / (2.0 * front), n), np.fft.irfft((b - q) / (2.0 * rear), n)


def _corner_fractions(dampers, springs) -> tuple[np.ndarray, np.ndarray] | None:
    """(damping, stiffness) fractions per corner, shape (4,) each; None if all are 1."""
    out = []
    for name, given, top in (("dampers", dampers, 2.0), ("springs", springs, 2.0)):
        values = np.ones(len(CORNERS))
        for corner, value in dict(given or {}).items():
            if corner not in CORNERS:
                raise ParameterError(f"{name}: unknown corner {corner!r}; valid: {list(CORNERS)}")
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not 0.0 <= value <= top or (name == "springs" and value == 0.0):
                raise ParameterError(f"{name}[{corner!r}] must be a fraction in "
                                     f"{'(0' if name == 'springs' else '[0'}, {top:g}], "
                                     f"got {value!r}")
            values[CORNERS.index(corner)] = float(value)
        out.append(values)
    if np.all(out[0] == 1.0) and np.all(out[1] == 1.0):
        return None
    return out[0], out[1]


def _check(record: Record) -> None:
    if not isinstance(record, Record):
        raise ParameterError(f"record must be a damperwatch Record, got {type(record).__name__}")
    if record.fs is None or not math.isfinite(record.fs) or record.fs <= 0:
        raise InputDataError(f"record sampling rate must be > 0 Hz, got {record.fs!r}")


def _missing_points(record: Record) -> str:
    has_front = any(p in record.channels for p in FRONT_POINTS)
    has_rear = any(p in record.channels for p in REAR_POINTS)
    if has_front and has_rear:
        return ""
    side = "front (B11, B12)" if not has_front else "rear (B21, B22)"
    return (f"the record has no {side} point (points {', '.join(record.channels)}): the "
            "speed comes from the delay between a front and a rear point")


def estimate_speed(record: Record, speed_kmh: float | None = None, *,
                   params: BogieParameters | None = None, refine: float = 0.05,
                   search_kmh: tuple[float, float] = SEARCH_KMH,
                   dampers: Mapping[str, float] | None = None,
                   springs: Mapping[str, float] | None = None) -> SpeedEstimate:
    """Estimate the running speed from the front-rear delay ``2 a_b / V`` of a record.

    Parameters
    ----------
    record : Record
        Accelerations [m/s^2] with at least one front point (B11 or B12) and
        one rear point (B21 or B22); both sides of each give the best estimate
        (their mean cancels the roll).  Only samples after ``analysis_start``
        are used.
    speed_kmh : float, optional
        A given (logged) speed [km/h], known to ``+/- refine``: the estimate
        is searched within ``+/- 1.25 refine`` of it (a quarter wider, so that
        a speed just ``refine`` off is found inside the window); a peak on the
        window's edge returns the given speed with ``from_data=False``, and
        so does a record that cannot give the speed (points missing).
        Default None: searched over ``search_kmh``.
    params : BogieParameters, optional
        Frame mass, pitch inertia, primary suspension and half wheelbase
        ``a_b`` (default Table 1).
    refine : float
        Relative half-width of the search around a given speed (default 0.05).
    search_kmh : (float, float)
        Speeds [km/h] searched when none is given (default 20-250).
    dampers, springs : mapping of str to float, optional
        Remaining damping (fraction of ``c_b``) and stiffness (fraction of
        ``k_b``) by corner (``"11"``, ...; corners not named are 1.0), e.g. the
        failed damper a detector found.  With all four corner points the inverse
        filters are then those of this bogie (:func:`_corner_inputs`), which
        removes the bias a failed damper gives the four-equal-corners filters
        (up to 15 % at 0 of c_b); with fewer points they are ignored.

    Returns
    -------
    SpeedEstimate

    Raises
    ------
    InputDataError
        No speed given and the record has no front or no rear point, or is too
        short for the searched delays.
    ParameterError
        A given speed, ``refine`` or ``search_kmh`` out of range.
    """
    _check(record)
    params = BogieParameters() if params is None else params
    corners = _corner_fractions(dampers, springs)
    if corners is not None and not all(c in record.channels for c in CORNER_POINTS):
        corners = None  # the per-corner filters need every corner's displacement
    if not (isinstance(refine, (int, float)) and 0 < refine < 0.5):
        raise ParameterError(f"refine must be a fraction in (0, 0.5), got {refine!r}")
    lo, hi = (float(v) for v in search_kmh)
    if not 0 < lo < hi <= 500:
        raise ParameterError(f"search_kmh must be (low, high) with 0 < low < high <= 500 km/h, "
                             f"got {search_kmh!r}")
    given = None
    if speed_kmh is not None:
        if isinstance(speed_kmh, bool) or not isinstance(speed_kmh, (int, float)) \
                or not math.isfinite(speed_kmh) or not 0 < speed_kmh <= 500:
            raise ParameterError(f"speed must be in (0, 500] km/h, got {speed_kmh!r}")
        given = float(speed_kmh)
        # Searched a quarter wider than +/-refine, so that a speed just at the stated
        # error is found inside the window rather than on its edge.
        lo, hi = given * (1.0 - WINDOW * refine), given * (1.0 + WINDOW * refine)
    missing = _missing_points(record)
    if missing:
        if given is None:
            raise InputDataError(f"cannot estimate the speed: {missing}; give the speed "
                                 "(--speed) or a record with front and rear points")
        return SpeedEstimate(given, refine * given, False, given, reason=missing)
    v_lo, v_hi = lo / 3.6, hi / 3.6
    tau_lo, tau_hi = 2.0 * params.a_b / v_hi, 2.0 * params.a_b / v_lo
    n = record.analysed().shape[1]
    nperseg = min(n, round(SEGMENT_S * record.fs))
    if n / record.fs < 4.0 * tau_hi or nperseg < 8:
        raise InputDataError(
            f"record too short to estimate the speed: {n / record.fs:.2f} s after the lead-in, "
            f"the delay at {lo:g} km/h is {tau_hi:.2f} s; use a record of at least "
            f"{4 * tau_hi:.1f} s or give the speed (--speed)")
    tau, sigma_tau, ratio, edge = _search(record, params, tau_lo, tau_hi, nperseg, corners)
    if given is not None and edge:
        return SpeedEstimate(given, refine * given, False, given, ratio,
                             "the delay's correlation peaks at the edge of "
                             f"+/-{WINDOW * refine:.1%} of the given speed: the speed may lie "
                             "outside it")
    speed = 2.0 * params.a_b / tau * 3.6
    sigma = speed * math.hypot(sigma_tau / tau, SYSTEMATIC)
    sides = None
    if corners is None and all(p in record.channels for p in CORNER_POINTS):
        # Each side on its own: they agree on a symmetric bogie and part when a damper
        # has failed (the frame filters then leak the roll into bounce and pitch).
        try:
            sides = tuple(2.0 * params.a_b / _search(record.select(pair), params, tau_lo,
                                                     tau_hi, nperseg)[0] * 3.6
                          for pair in (("B11", "B21"), ("B12", "B22")))
        except InputDataError:  # a side with no correlated delay: no spread to add
            sides = None
        if sides is not None:
            sigma = math.hypot(sigma, 0.5 * (sides[0] - sides[1]))
    return SpeedEstimate(float(speed), float(sigma), True, given, ratio, sides_kmh=sides)


def _search(record: Record, params: BogieParameters, tau_lo: float, tau_hi: float,
            nperseg: int, corners=None) -> tuple[float, float, float, bool]:
    """The delay [s] with its statistical standard deviation, the peak ratio, and
    whether the peak lies on the edge of the lags searched."""
    f, c12, coh, duration = _inputs(record, params, nperseg, corners)
    keep = (f > 0) & (coh > 0)  # only bins with weight enter the lag scan (speed)
    if not keep.any():
        raise InputDataError("the front and rear points share no coherent band below "
                             f"{MAX_FREQUENCY:g} Hz: no speed in the data; give the speed "
                             "(--speed)")
    weighted = np.zeros_like(c12)
    weighted[keep] = coh[keep] / (1.0 - coh[keep]) * c12[keep] / np.maximum(
        np.abs(c12[keep]), np.finfo(float).tiny)
    top = int(np.flatnonzero(keep)[-1]) + 1  # >= 2: the bin f = 0 never has weight
    grid, f, c12, coh = f[:top], f[keep], c12[keep], coh[keep]
    taus = np.linspace(tau_lo, tau_hi, N_LAGS)
    # R(tau) = sum_f W C(f) exp(+i 2 pi f tau), C = E[conj(U1) U2] = |U1|^2 exp(-i 2 pi f t_true).
    # The Welch bins and the lags are both evenly spaced: one chirp-z sum over the bins up
    # to the last one with weight (the others weigh 0) instead of N_LAGS x bins exponentials.
    corr = cosine_sum(weighted[None, :top], 2.0 * np.pi * grid, tau_lo, taus[1] - taus[0],
                      N_LAGS)[0]
    best = int(np.argmax(corr))
    interior = (corr[1:-1] > corr[:-2]) & (corr[1:-1] >= corr[2:])
    peaks = np.flatnonzero(interior) + 1
    others = corr[peaks[np.abs(peaks - best) > 1]]
    ratio = float(corr[best] / others.max()) if others.size and others.max() > 0 else math.inf
    if corr[best] <= 0:
        raise InputDataError("the front and rear points are not correlated at any delay "
                             "searched: no speed in the data; give the speed (--speed)")
    # Sub-grid peak: parabola through the best lag and its neighbours.
    tau = taus[best]
    if 0 < best < N_LAGS - 1:
        a, b, c = corr[best - 1:best + 2]
        denom = a - 2 * b + c
        if denom < 0:
            tau += 0.5 * (a - c) / denom * (taus[1] - taus[0])
    df = record.fs / nperseg  # Welch bin width
    fisher = 2.0 * duration * np.sum((2 * np.pi * f) ** 2 * coh / (1.0 - coh)) * df
    sigma_tau = math.sqrt(1.0 / fisher) + 0.5 * (taus[1] - taus[0]) if fisher > 0 else math.inf
    return float(tau), float(sigma_tau), ratio, best in (0, N_LAGS - 1)
