"""Figure 7: RMS at the five points versus speed, the critical point, the wheelbase filter.

Closed form on a fine speed grid, time-domain records at coarser speeds.  For
equal dampers the frame does not roll, and the acceleration above a corner is
bounce plus or minus the pitch part, ``a_front = a_B + a_P``,
``a_rear = a_B - a_P`` with ``a_P = a_b theta_b''``.  So

    MS_front - MS_rear = 4 X,   X = sum_p U_p^2 Re(H_B,p conj(H_P,p)) / 2,

the bounce-pitch cross term.  The trailing wheelset sees the same track
``2 a_b / V`` later, so bounce is driven by ``cos(Omega a_b)`` and pitch by
``i sin(Omega a_b)`` times the irregularity (the geometric filter of the
wheelbase); then

    X = 1/4 sum_p U_p^2 sin(2 a_b Omega_p) Im(H_b conj(H_p)),

with ``H_b`` the bounce per unit irregularity under all wheels and ``H_p`` the
pitch part per unit front-up, rear-down irregularity.  X is non-zero because
bounce and pitch respond with different phases (different natural frequencies
and damping), and it changes sign with ``sin(2 a_b Omega)``: the wheelbase,
measured in the wavelengths that excite the frame, decides whether the front or
the rear points vibrate more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from damperwatch.experiments.ensemble import Condition, SeedStatistics, closed_form, rms_columns
from damperwatch.experiments.settings import ReproductionSettings
from damperwatch.experiments.tables import Table, markdown_table
from damperwatch.simulators.dofs import POINTS
from damperwatch.simulators.frequency_response import track_response, wheel_response
from damperwatch.simulators.modes import modes
from damperwatch.simulators.parameters import BogieParameters
from damperwatch.simulators.simulate import expected_rms, kmh_to_ms

__all__ = [
    "SpeedSweep",
    "bounce_pitch_parts",
    "compute",
    "conditions",
    "critical_point",
    "cross_term_centroid",
    "filter_speeds",
]

#: Two RMS values closer than this (relative) are the same point (symmetric pairs).
TIE_RTOL = 1e-9
FRONT, REAR = 1, 3  # indices of B11 and B21 in POINTS


def critical_point(rms: np.ndarray) -> str:
    """Name of the point(s) with the highest RMS, ties joined: ``"B21=B22"``.

    Parameters
    ----------
    rms : ndarray, shape (5,)
        RMS at ``POINTS`` [m/s^2].
    """
    top = float(np.max(rms))
    return "=".join(p for p, r in zip(POINTS, rms) if r >= top * (1 - TIE_RTOL))


def bounce_pitch_parts(speed_kmh: float, params: BogieParameters, track) -> tuple[float, ...]:
    """Mean squares of the bounce and pitch parts above a corner, and their cross term.

    With ``a_P = (a_B11 + a_B12 - a_B21 - a_B22) / 4`` (pitch acceleration times
    ``a_b``), ``MS_front = MS_B + MS_P + 2 X`` and ``MS_rear = MS_B + MS_P - 2 X``
    for equal dampers (ensemble averages over the track phases).

    Parameters
    ----------
    speed_kmh : float
        Running speed [km/h].
    params : BogieParameters
        The bogie.
    track : TrackSettings
        The track (spectrum); only its wavenumbers and amplitudes are used.

    Returns
    -------
    ms_bounce, ms_pitch, cross : float
        [m^2/s^4].
    """
    vertical, _ = track_response(track.wavenumbers, kmh_to_ms(speed_kmh), params)
    weight = track.amplitudes**2
    bounce = vertical[:, 0]
    pitch = (vertical[:, 1] + vertical[:, 2] - vertical[:, 3] - vertical[:, 4]) / 4
    return (float(0.5 * np.sum(weight * np.abs(bounce) ** 2)),
            float(0.5 * np.sum(weight * np.abs(pitch) ** 2)),
            float(0.5 * np.sum(weight * np.real(bounce * np.conj(pitch)))))


def cross_term_centroid(speed_kmh: float, params: BogieParameters, track) -> float:
    """Centroid frequency [Hz] of the front-rear cross term at a speed.

    ``X = -1/4 sum_p w_p sin(2 a_b Omega_p)`` with the weights
    ``w_p = U_p^2 |Im(H_b conj(H_p))| >= 0`` (``Im(H_b conj(H_p)) < 0`` at every
    frequency: bounce, the lower mode, lags pitch).  The centroid of ``w_p`` over
    ``omega_p = V Omega_p`` is the frequency whose wavelength ``V / f`` decides the
    sign of X: front higher while ``2 a_b`` lies between half and one such
    wavelength, rear higher once ``2 a_b`` is below half of it.

    Parameters
    ----------
    speed_kmh : float
        Running speed [km/h].
    params : BogieParameters
        The bogie.
    track : TrackSettings
        The track (spectrum); only its wavenumbers and amplitudes are used.
    """
    v = kmh_to_ms(speed_kmh)
    H = wheel_response(v * track.wavenumbers, params)  # (P, 5, 4)
    wheel_sign = np.array([1.0, 1.0, -1.0, -1.0])
    bounce = H[:, 0, :].sum(axis=1)
    pitch = ((H[:, 1] + H[:, 2] - H[:, 3] - H[:, 4]) / 4 * wheel_sign).sum(axis=1)
    weight = track.amplitudes**2 * np.abs(np.imag(bounce * np.conj(pitch)))
    return float(np.sum(weight * v * track.wavenumbers) / np.sum(weight) / (2 * math.pi))


def filter_speeds(frequency: float, wheelbase: float, speed_range: tuple[float, float]
                  ) -> list[tuple[int, float]]:
    """Speeds where the wheelbase is a multiple of half the wavelength at a frequency.

    ``2 a_b = k lambda / 2`` with ``lambda = V / f``, so ``V = 2 (2 a_b) f / k``:
    k even, the wheelbase is a whole number of wavelengths (pitch cancelled,
    bounce passes in full); k odd, an odd number of half-waves (bounce cancelled,
    pitch doubled).  The front-rear cross term changes sign at every such speed.

    Parameters
    ----------
    frequency : float
        Frequency [Hz].
    wheelbase : float
        Wheelbase ``2 a_b`` [m].
    speed_range : (float, float)
        Lowest and highest speed [km/h].

    Returns
    -------
    list of (k, speed_kmh)
        Within ``speed_range`` [km/h], highest speed first.
    """
    out = []
    k = 1
    while True:
        v = 2 * wheelbase * frequency / k * 3.6
        if v < speed_range[0]:
            return out
        if v <= speed_range[1]:
            out.append((k, v))
        k += 1


def conditions(settings: ReproductionSettings) -> list[Condition]:
    """Healthy bogie at each time-domain speed.

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    """
    return [Condition(f"figure7 {v:g}", float(v), params=settings.params, track=settings.track)
            for v in settings.time_domain_speeds_kmh]


@dataclass(frozen=True)
class SpeedSweep:
    """Result of experiment 2.

    Attributes
    ----------
    speeds : ndarray, shape (n,)
        Closed-form speeds [km/h].
    rms : ndarray, shape (n, 5)
        Closed-form RMS [m/s^2].
    parts : ndarray, shape (n, 3)
        ``MS_B``, ``MS_P`` and the cross term ``X`` [m^2/s^4] (see module doc).
    centroid : ndarray, shape (n,)
        Centroid frequency of the cross term [Hz] (:func:`cross_term_centroid`).
    swaps : list of (float, str)
        Speeds [km/h] where front and rear swap, with the side higher above.
    td_speeds : ndarray, shape (m,)
    td_closed : ndarray, shape (m, 5)
    td_stats : dict of str to list of SeedStatistics
    mode_frequencies : dict of str to float
        Frame bounce and pitch natural frequencies and the cross-spectrum peak [Hz].
    wheelbase : float
        ``2 a_b`` [m].
    shortest_wavelength : float
        Shortest track wavelength [m].
    speed_range : (float, float)
    """

    speeds: np.ndarray
    rms: np.ndarray
    parts: np.ndarray
    centroid: np.ndarray
    swaps: list
    td_speeds: np.ndarray
    td_closed: np.ndarray
    td_stats: dict
    mode_frequencies: dict
    wheelbase: float
    shortest_wavelength: float
    speed_range: tuple

    @property
    def critical(self) -> list[str]:
        """Critical point at each closed-form speed."""
        return [critical_point(r) for r in self.rms]

    def critical_ranges(self) -> list[tuple[float, float, str]]:
        """Contiguous speed ranges [km/h] with the same critical point."""
        out: list[list] = []
        for v, c in zip(self.speeds, self.critical):
            if out and out[-1][2] == c:
                out[-1][1] = float(v)
            else:
                out.append([float(v), float(v), c])
        return [tuple(r) for r in out]

    def _centroid_at(self, speed_kmh: float) -> float:
        return float(np.interp(speed_kmh, self.speeds, self.centroid))

    def filter_rows(self) -> list[dict]:
        """Wheelbase-filter speeds for the frame frequencies."""
        rows = []
        for name, f in self.mode_frequencies.items():
            rows.append({"frequency_name": name, "frequency_Hz": f, "k": 0,
                         "wheelbase_over_wavelength": math.nan,
                         "speed_km_h": self.shortest_wavelength * f * 3.6,
                         "effect": f"enters the excitation band (lambda = "
                                   f"{self.shortest_wavelength:g} m)"})
            for k, v in filter_speeds(f, self.wheelbase, self.speed_range):
                effect = ("pitch cancelled, bounce passes" if k % 2 == 0
                          else "bounce cancelled, pitch doubled")
                rows.append({"frequency_name": name, "frequency_Hz": f, "k": k,
                             "wheelbase_over_wavelength": k / 2, "speed_km_h": v,
                             "effect": effect + "; front-rear cross term changes sign"})
        return rows

    def tables(self) -> list[Table]:
        """Closed-form sweep, time-domain check, critical ranges, swaps, filter speeds."""
        sweep = []
        for v, r, (mb, mp, x), fc, c in zip(self.speeds, self.rms, self.parts, self.centroid,
                                            self.critical):
            row = {"speed_km_h": float(v)}
            row.update({f"{p}_rms_closed_form_m_s2": float(r[i]) for i, p in enumerate(POINTS)})
            row.update({"critical_point": c,
                        "front_rear_difference_percent": 100 * (r[FRONT] / r[REAR] - 1),
                        "bounce_mean_square_m2_s4": mb, "pitch_mean_square_m2_s4": mp,
                        "bounce_pitch_cross_term_m2_s4": x,
                        "cross_term_centroid_frequency_Hz": fc,
                        "wheelbase_over_centroid_wavelength": self.wheelbase * fc / kmh_to_ms(v)})
            sweep.append(row)
        td = []
        for j, v in enumerate(self.td_speeds):
            for i, p in enumerate(POINTS):
                row = {"speed_km_h": float(v), "point": p}
                row.update(rms_columns(self.td_closed[j, i],
                                       {s: lst[j] for s, lst in self.td_stats.items()}, i))
                td.append(row)
        ranges = [{"from_speed_km_h": a, "to_speed_km_h": b, "critical_point": c}
                  for a, b, c in self.critical_ranges()]
        swaps = [{"speed_km_h": v, "higher_above": side} for v, side in self.swaps]
        return [
            Table("figure7_rms_vs_speed", "Closed-form RMS versus speed, healthy bogie", sweep),
            Table("figure7_time_domain", "RMS versus speed: closed form and records", td),
            Table("figure7_critical_points", "Critical point (highest RMS) by speed range",
                  ranges),
            Table("figure7_front_rear_swaps", "Speeds where front and rear points swap", swaps),
            Table("figure7_wheelbase_filter", "Wheelbase filter: speeds where 2 a_b = k "
                  "lambda / 2 at the frame frequencies", self.filter_rows()),
        ]

    def plot(self, folder: str) -> str:
        """Write ``figure7_rms_vs_speed.png``; return its path.

        Parameters
        ----------
        folder : str
            Existing folder to write the figure into.
        """
        from damperwatch.experiments.plotting import (
            POINT_COLOURS,
            POINT_STYLES,
            new_figure,
            plot_records,
            save,
        )

        fig, axes = new_figure(4, 1, size=(9.0, 12.0), sharex=True,
                               gridspec_kw={"height_ratios": [3, 1, 1.6, 1.6]})
        ax = axes[0, 0]
        for i, p in enumerate(POINTS):
            ax.plot(self.speeds, self.rms[:, i], POINT_STYLES[p], color=POINT_COLOURS[p],
                    lw=1.4, label=f"{p} closed form")
        for n, i in enumerate((0, FRONT, REAR)):
            plot_records(ax, self.td_speeds, self.td_stats, i, POINT_COLOURS[POINTS[i]],
                         offset=1.2, label=n == 0)
        ax.set_ylabel("RMS acceleration [m/s²]")
        ax.set_title("(a) RMS at the reference points, healthy bogie, QN1 track "
                     "(records shown at B, B11, B21)")
        ax.legend(fontsize=8, ncol=2, loc="upper left")

        ax = axes[1, 0]
        labels = sorted(set(self.critical), key=lambda c: POINTS.index(c.split("=")[0]))
        ax.step(self.speeds, [labels.index(c) for c in self.critical], where="mid",
                color="tab:purple")
        ax.set_yticks(range(len(labels)), labels)
        ax.set_ylim(-0.5, len(labels) - 0.5)
        ax.set_title("(b) critical point (highest RMS)")

        ax = axes[2, 0]
        a_b = self.wheelbase / 2
        fine = np.linspace(self.speeds[0], self.speeds[-1], 2000)  # analytic: any grid
        fb, fp = self.mode_frequencies["frame bounce"], self.mode_frequencies["frame pitch"]
        ax.plot(fine, np.abs(np.cos(2 * math.pi * fb * a_b / kmh_to_ms(fine))),
                color="tab:green",
                label=f"bounce |cos(ω a_b / V)| at the bounce frequency {fb:.2f} Hz")
        ax.plot(fine, np.abs(np.sin(2 * math.pi * fp * a_b / kmh_to_ms(fine))), "--",
                color="tab:brown",
                label=f"pitch |sin(ω a_b / V)| at the pitch frequency {fp:.2f} Hz")
        ax.set_ylabel("filter gain [-]")
        ax.set_title("(c) geometric filter of the wheelbase at the frame frequencies")
        ax.legend(fontsize=7, ncol=2, loc="lower right")

        ax = axes[3, 0]
        v = kmh_to_ms(self.speeds)
        mb, mp, x = self.parts.T
        ax.plot(self.speeds, 100 * 2 * x / (mb + mp), color="tab:purple",
                label="(MS front - MS rear) / (MS front + MS rear)")
        ax.axhline(0, color="tab:purple", lw=0.6)
        ax.set_ylabel("front-rear contrast [%]")
        twin = ax.twinx()
        twin.plot(self.speeds, self.wheelbase * self.centroid / v, ":", color="0.3",
                  label="2a_b / λ at the cross-term centroid (right)")
        twin.axhline(0.5, color="0.3", lw=0.6, ls=":")
        twin.set_ylabel("2a_b / λ [-]")
        for speed, _ in self.swaps:
            for a in axes[:, 0]:
                a.axvline(speed, color="0.5", lw=0.8, ls=":")
        ax.set_xlabel("speed [km/h]")
        ax.set_title("(d) front-rear contrast and the wheelbase in dominant wavelengths "
                     "(dotted vertical: swap)")
        lines = ax.get_legend_handles_labels()
        more = twin.get_legend_handles_labels()
        ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=8, loc="upper right")
        return save(fig, folder, "figure7_rms_vs_speed")

    def markdown(self) -> str:
        """Report section."""
        at = [float(v) for v in self.td_speeds]
        rows = []
        for j, v in enumerate(at):
            i = int(np.argmin(np.abs(self.speeds - v)))
            row = [f"{v:g}", *[float(r) for r in self.rms[i]], self.critical[i]]
            for s in self.td_stats.values():
                rec = s[j].rms
                row += [f"{rec[:, FRONT].mean():.3f} ± {rec[:, FRONT].std(ddof=1):.3f}",
                        f"{rec[:, REAR].mean():.3f} ± {rec[:, REAR].std(ddof=1):.3f}"]
            rows.append(row)
        header = ["speed [km/h]", *[f"{p} [m/s²]" for p in POINTS], "critical"]
        for name in self.td_stats:
            header += [f"B11 {name} records", f"B21 {name} records"]
        ranges = "; ".join(f"{a:g}-{b:g} km/h: {c}" for a, b, c in self.critical_ranges())
        swaps = ", ".join(f"{v:.1f} km/h ({side} higher above)" for v, side in self.swaps)
        why = " ".join(
            f"At {v:.1f} km/h the cross term's centroid frequency is "
            f"{self._centroid_at(v):.2f} Hz, whose wavelength "
            f"{kmh_to_ms(v) / self._centroid_at(v):.2f} m is "
            f"{kmh_to_ms(v) / self._centroid_at(v) / self.wheelbase:.2f} wheelbases: the swap "
            "is where the wheelbase is half the dominant wavelength." for v, _ in self.swaps)
        filt = markdown_table(
            ["frequency", "f [Hz]", "k", "2a_b / λ", "speed [km/h]", "effect"],
            [[r["frequency_name"], r["frequency_Hz"], r["k"], r["wheelbase_over_wavelength"],
              r["speed_km_h"], r["effect"]] for r in self.filter_rows()], digits=2)
        return "\n\n".join([
            "## Figure 7: RMS versus speed, critical point",
            "![Figure 7](figure7_rms_vs_speed.png)",
            f"Critical point by speed range (closed form, "
            f"{self.speeds[1] - self.speeds[0]:g} km/h steps): {ranges}.",
            f"Front and rear points swap at: {swaps or 'no speed in the range'}. {why}",
            "Closed-form RMS at the time-domain speeds, with the records (mean ± std, m/s²):",
            markdown_table(header, rows),
            "Wheelbase filter (2 a_b = k λ / 2 at the frame frequencies):",
            filt,
        ])


def _swaps(speeds: np.ndarray, rms: np.ndarray, params: BogieParameters, track
           ) -> list[tuple[float, str]]:
    diff = rms[:, FRONT] - rms[:, REAR]

    def f(v: float) -> float:
        r = expected_rms(v, params=params, track=track)
        return r["B11"] - r["B21"]

    out = []
    for i in np.flatnonzero(np.sign(diff[1:]) * np.sign(diff[:-1]) < 0):
        v = scipy.optimize.brentq(f, speeds[i], speeds[i + 1], xtol=1e-4)
        out.append((float(v), "front" if diff[i + 1] > 0 else "rear"))
    return out


def compute(settings: ReproductionSettings,
            stats: dict[tuple[str, str], SeedStatistics]) -> SpeedSweep:
    """Experiment 2: closed-form sweep plus the run's records.

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    stats : dict of (str, str) to SeedStatistics
        Per-seed record results of the run, keyed by (condition key, synthesis).
    """
    p, t = settings.params, settings.track
    speeds = settings.closed_form_speeds_kmh
    rms = np.array([[r[q] for q in POINTS]
                    for r in (expected_rms(float(v), params=p, track=t) for v in speeds)])
    parts = np.array([bounce_pitch_parts(float(v), p, t) for v in speeds])
    centroid = np.array([cross_term_centroid(float(v), p, t) for v in speeds])
    labels = {m.label: m.natural_frequency for m in modes(p)}
    freqs = {"frame bounce": labels["frame bounce"], "frame pitch": labels["frame pitch"]}
    swaps = _swaps(speeds, rms, p, t)
    for v, _ in swaps:
        freqs[f"cross-term centroid at {v:.1f} km/h"] = cross_term_centroid(v, p, t)
    conds = conditions(settings)
    return SpeedSweep(
        speeds=speeds, rms=rms, parts=parts, centroid=centroid, swaps=swaps,
        td_speeds=np.array([c.speed_kmh for c in conds]),
        td_closed=np.array([closed_form(c) for c in conds]),
        td_stats={s: [stats[(c.key, s)] for c in conds] for s in settings.syntheses},
        mode_frequencies=freqs, wheelbase=2 * p.a_b, shortest_wavelength=t.wavelength_min,
        speed_range=tuple(settings.speed_range_kmh),
    )
