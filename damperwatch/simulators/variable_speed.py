"""Simulation at a speed that varies along the track (acceleration, braking).

The bogie-track model is linear and time-invariant: only its input changes
with the speed.  With the leading wheelset at ``x(t)``, ``dx/dt = v(x)``, the
wheels see ``u_1k(t) = eta_k(x(t))`` and ``u_2k(t) = eta_k(x(t) - 2 a_b)``, at
the rates ``du/dt = eta_k'(x) v(t)``; the smoothing of eq. (44) applies at each
wheel's own position.  The input is held as a cubic over each step (Hermite,
from these values and rates), for which the recurrence of
:func:`~damperwatch.simulators.state_space.discretise` is exact: the same
discretisation as :func:`~damperwatch.simulators.simulate.simulate` with
``method="recurrence"``, on an input sampled along ``x(t)`` instead of ``V t``.

The speed profile is piecewise linear in distance, ``v(x)`` between the
points of a :class:`SpeedProfile`.  On a segment ``v = v0 + g (x - x0)`` the
motion is known in closed form, ``v(t) = v0 exp(g (t - t0))`` and ``x(t) = x0 +
(v(t) - v0) / g`` (``x0 + v0 (t - t0)`` for ``g = 0``), so no ODE solver is
involved either.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.signal

from damperwatch import __version__
from damperwatch.exceptions import InputDataError, ParameterError, SamplingRateError
from damperwatch.records import Record
from damperwatch.simulators.dofs import POINTS
from damperwatch.simulators.parameters import BogieParameters, DamperState
from damperwatch.simulators.simulate import (
    DEFAULT_FS,
    MAX_PHASE_STEP,
    MIN_SAMPLES_PER_WAVE,
    TRANSIENT_DECAY,
)
from damperwatch.simulators.state_space import discretise, state_space
from damperwatch.simulators.track import TrackProfile, TrackSettings, smoothing, synthesise

__all__ = ["SpeedProfile", "simulate_varying_speed"]

#: Positions evaluated at once when summing the track's sinusoids.
_CHUNK = 4096


@dataclass(frozen=True)
class SpeedProfile:
    """Running speed as a piecewise-linear function of the distance run.

    Parameters
    ----------
    distance : ndarray, shape (n,)
        Positions of the leading wheelset [m], increasing, the first 0.
    speed_kmh : ndarray, shape (n,)
        Speed at each position [km/h], in (0, 500].  Beyond the last point the
        last speed holds.
    """

    distance: np.ndarray
    speed_kmh: np.ndarray

    def __post_init__(self) -> None:
        d = np.asarray(self.distance, dtype=float)
        v = np.asarray(self.speed_kmh, dtype=float)
        if d.ndim != 1 or d.shape != v.shape or d.size < 1:
            raise ParameterError(f"speed profile needs distances and speeds of one shape, got "
                                 f"{d.shape} and {v.shape}")
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(v))):
            raise ParameterError("speed profile holds NaN or infinite values")
        if d[0] != 0 or np.any(np.diff(d) <= 0):
            raise ParameterError("speed profile distances must start at 0 m and increase")
        if np.any(v <= 0) or np.any(v > 500):
            raise ParameterError(f"speed profile speeds must be in (0, 500] km/h, got "
                                 f"{v.min():g}-{v.max():g}")
        object.__setattr__(self, "distance", d)
        object.__setattr__(self, "speed_kmh", v)

    @classmethod
    def ramp(cls, start_kmh: float, end_kmh: float, length: float) -> SpeedProfile:
        """Speed linear in distance, ``start_kmh`` at 0 to ``end_kmh`` at ``length`` m.

        Parameters
        ----------
        start_kmh, end_kmh : float
            Speeds [km/h] at 0 m and at ``length``.
        length : float
            Distance of the ramp [m], > 0.
        """
        if not (isinstance(length, (int, float)) and length > 0):
            raise ParameterError(f"ramp length must be > 0 m, got {length!r}")
        return cls(np.array([0.0, float(length)]), np.array([float(start_kmh),
                                                             float(end_kmh)]))

    @classmethod
    def constant(cls, speed_kmh: float) -> SpeedProfile:
        """A constant speed [km/h].

        Parameters
        ----------
        speed_kmh : float
            Running speed [km/h].
        """
        return cls(np.array([0.0]), np.array([float(speed_kmh)]))

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> SpeedProfile:
        """Read ``distance_m,speed_kmh`` rows (header line first; ``#`` lines are comments).

        Parameters
        ----------
        path : path-like
            CSV file.

        Raises
        ------
        InputDataError
            Missing file, wrong header, a cell that is not a number, or a profile
            that :class:`SpeedProfile` refuses (naming the problem).
        """
        path = Path(path)
        where = f"speed profile {str(path)!r}"
        if not path.is_file():
            raise InputDataError(f"{where} does not exist")
        rows = [r for r in csv.reader(line for line in path.read_text().splitlines()
                                      if line.strip() and not line.lstrip().startswith("#"))]
        if not rows or [c.strip() for c in rows[0]] != ["distance_m", "speed_kmh"]:
            raise InputDataError(f"{where} must start with the header distance_m,speed_kmh")
        try:
            table = np.array([[float(c) for c in r] for r in rows[1:]], dtype=float)
        except ValueError:
            raise InputDataError(f"{where} holds a cell that is not a number") from None
        if table.ndim != 2 or table.shape[0] < 1 or table.shape[1] != 2:
            raise InputDataError(f"{where} needs rows of two numbers: distance_m,speed_kmh")
        try:
            return cls(table[:, 0], table[:, 1])
        except ParameterError as exc:
            raise InputDataError(f"{where}: {exc}") from None

    def at(self, x: np.ndarray) -> np.ndarray:
        """Speed [km/h] at positions ``x`` [m] (linear between points, constant beyond).

        Parameters
        ----------
        x : ndarray
            Positions [m].
        """
        return np.interp(x, self.distance, self.speed_kmh)

    def motion(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and speed [m/s] of the leading wheelset at ``time`` [s] (closed form).

        Parameters
        ----------
        time : ndarray, shape (n,)
            Instants [s], t = 0 at x = 0.

        Returns
        -------
        x, v : ndarray, shape (n,)
        """
        t = np.asarray(time, dtype=float)
        d = np.append(self.distance, np.inf)
        v = np.append(self.speed_kmh, self.speed_kmh[-1]) / 3.6
        # Time at each profile point: integral of dx / v over each linear segment.
        t_points = [0.0]
        for i in range(len(self.distance) - 1):
            dx, v0, v1 = d[i + 1] - d[i], v[i], v[i + 1]
            t_points.append(t_points[-1] + (dx / v0 if v1 == v0 else
                                            dx * math.log(v1 / v0) / (v1 - v0)))
        t_points = np.array(t_points)
        seg = np.clip(np.searchsorted(t_points, t, side="right") - 1, 0, len(t_points) - 1)
        x0, v0, t0 = d[seg], v[seg], t_points[seg]
        last = seg == len(self.distance) - 1
        g = np.where(last, 0.0, (v[seg + 1] - v0) / np.where(last, 1.0, d[seg + 1] - x0))
        tau = t - t0
        flat = np.abs(g * tau) < 1e-9
        g_safe = np.where(flat, 1.0, g)
        vt = np.where(flat, v0 * (1 + g * tau), v0 * np.exp(g_safe * tau))
        xt = np.where(flat, x0 + v0 * tau * (1 + 0.5 * g * tau), x0 + (vt - v0) / g_safe)
        return xt, vt

    def duration(self, length: float) -> float:
        """Time [s] to run ``length`` m from x = 0.

        Parameters
        ----------
        length : float
            Distance [m].
        """
        lo, hi = 0.0, length / (self.speed_kmh.min() / 3.6) * 1.001 + 1.0
        for _ in range(200):  # bisection on the monotonic x(t)
            mid = 0.5 * (lo + hi)
            if self.motion(np.array([mid]))[0][0] < length:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-12 * hi:
                break
        return hi


def _wheel_inputs(profile: TrackProfile, x: np.ndarray, v: np.ndarray, wheelbase: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Irregularity (4, n) [m] and its rate (4, n) [m/s] under wheels 11, 12, 21, 22."""
    n = x.size
    u, udot = np.empty((4, n)), np.empty((4, n))
    L0 = profile.settings.smoothing_length
    rails = profile.rails
    slopes = rails * (1j * profile.wavenumbers)
    for j in range(2):
        xj = x - j * wheelbase
        f, df = smoothing(xj, L0)
        for a in range(0, n, _CHUNK):
            b = min(n, a + _CHUNK)
            # TrackProfile.unsmoothed, with one phase matrix for the value and the slope.
            phase = np.exp(1j * np.outer(profile.wavenumbers, xj[a:b]))
            s = (rails @ phase).real
            ds = (slopes @ phase).real
            u[2 * j:2 * j + 2, a:b] = f[a:b] * s
            udot[2 * j:2 * j + 2, a:b] = v[a:b] * (df[a:b] * s + f[a:b] * ds)
    return u, udot


def _recurrence(params: BogieParameters, damper: DamperState, dt: float, u: np.ndarray,
                udot: np.ndarray) -> np.ndarray:
    """Exact cubic-hold response (5, n) from rest, in modal coordinates of ``Phi``."""
    model = state_space(params, damper)
    disc = discretise(model, dt)
    mu, V = np.linalg.eig(disc.Phi)
    Vinv = np.linalg.inv(V)
    hud = dt * udot
    f = (disc.G0 @ u[:, :-1] + disc.G1 @ u[:, 1:] + disc.H0 @ hud[:, :-1]
         + disc.H1 @ hud[:, 1:])
    zf = Vinv @ f  # (22, n-1) complex
    z = np.zeros((mu.size, u.shape[1]), dtype=complex)
    for i, m in enumerate(mu):
        z[i, 1:] = scipy.signal.lfilter([1.0], [1.0, -m], zf[i])
    x = (V @ z).real
    return model.C @ x + model.D @ u


def simulate_varying_speed(
    speed_profile: SpeedProfile,
    damper: DamperState | None = None,
    params: BogieParameters | None = None,
    track: TrackSettings | TrackProfile | None = None,
    seed: int | None = 0,
    fs: float = DEFAULT_FS,
) -> Record:
    """Simulate a run at a speed that varies with the distance (see the module docstring).

    Parameters
    ----------
    speed_profile : SpeedProfile
        Speed [km/h] against the leading wheelset's distance [m].
    damper : DamperState, optional
        Damping (and spring) fraction of each corner; healthy by default.
    params : BogieParameters, optional
        Physical parameters; Table 1 by default.
    track : TrackSettings or TrackProfile, optional
        Settings to synthesise from (with ``seed``) or a ready profile.
    seed : int or None
        Seed of the track synthesis (ignored when ``track`` is a profile).
    fs : float
        Sampling rate [Hz]; the internal step is a fraction of ``1 / fs`` chosen
        for the highest speed, as in :func:`~damperwatch.simulators.simulate.simulate`.

    Returns
    -------
    Record
        Accelerations at B, B11, B12, B21, B22 [m/s^2], shape (5, n), from the
        leading wheelset at 0 until it reaches the track's end, with
        ``speed_trace`` [km/h] per sample (``speed_kmh`` its mean after the
        lead-in).

    Raises
    ------
    SamplingRateError
        If ``fs`` does not resolve the shortest wavelength at the highest speed.
    ParameterError
        A track too short for the lead-in, or an invalid parameter.
    """
    if not isinstance(speed_profile, SpeedProfile):
        raise ParameterError(f"speed_profile must be a SpeedProfile, got "
                             f"{type(speed_profile).__name__}")
    p, d = params or BogieParameters(), damper or DamperState()
    profile = track if isinstance(track, TrackProfile) else synthesise(track, seed)
    settings = profile.settings
    on_track = speed_profile.distance[speed_profile.distance <= settings.length]
    v_max = float(speed_profile.at(np.append(on_track, settings.length)).max()) / 3.6
    f_max = v_max / settings.wavelength_min
    if not (isinstance(fs, (int, float)) and math.isfinite(fs)) or \
            fs < MIN_SAMPLES_PER_WAVE * f_max:
        raise SamplingRateError(
            f"sampling rate {fs!r} Hz does not resolve the track excitation up to "
            f"{f_max:.2f} Hz at the profile's top speed {v_max * 3.6:g} km/h; use fs >= "
            f"{math.ceil(MIN_SAMPLES_PER_WAVE * f_max)} Hz")
    duration = speed_profile.duration(settings.length)
    n = math.floor(duration * fs + 1e-9) + 1
    substeps = max(1, math.ceil(2 * math.pi * f_max / (MAX_PHASE_STEP * fs)))
    dt = 1.0 / (fs * substeps)
    time = np.arange((n - 1) * substeps + 1) * dt
    x, v = speed_profile.motion(time)
    u, udot = _wheel_inputs(profile, x, v, 2 * p.a_b)
    acc = _recurrence(p, d, dt, u, udot)[:, ::substeps]
    # Lead-in: the trailing wheelset past the smoothing, then the slowest transient decayed.
    rate = float(np.min(-np.linalg.eigvals(state_space(p, d).A).real))
    x_out = x[::substeps]
    past = np.flatnonzero(x_out >= settings.smoothing_length + 2 * p.a_b)
    if past.size == 0:
        raise ParameterError(f"track length {settings.length:g} m is too short for the lead-in")
    start = past[0] / fs + math.log(1 / TRANSIENT_DECAY) / rate
    if start >= (n - 1) / fs * 0.9:
        raise ParameterError(f"track length {settings.length:g} m is too short: the lead-in "
                             f"alone takes {float(np.interp(start, time, x)):.0f} m")
    trace = v[::substeps] * 3.6
    meta = {"speed_profile": {"distance_m": speed_profile.distance.tolist(),
                              "speed_kmh": speed_profile.speed_kmh.tolist()},
            "fs": float(fs), "seed": profile.seed, "damping_fractions": d.damping_dict(),
            "stiffness_fractions": d.stiffness_dict(), "failed": d.failed,
            "track": settings.to_dict(), "parameters": p.to_dict(),
            "damperwatch_version": __version__}
    return Record(acc, float(fs), POINTS, None, float(start), meta, trace)
