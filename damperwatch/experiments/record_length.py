"""Why a record's RMS differs from the closed form, and by how much.

The closed form is the mean square of a sum of sinusoids over infinite time,
``MS = sum_p W_p / 2`` with ``W_p = |Y_p|^2`` the squared output phasor of
component p.  A record's mean square over ``n`` samples of step ``dt`` is

    MS_T = MS + sum_{p<q} [Re(Y_p conj(Y_q) S(w_p - w_q)) + Re(Y_p Y_q S(w_p + w_q))]
              + sum_p Re(Y_p^2 S(2 w_p)) / 2,

with ``S`` the window average of ``exp(i w t)``, ``|S(w)| = |sin(n w dt / 2) /
(n sin(w dt / 2))|``.  The cross terms between neighbouring components do not
average out over a finite record.  Over random phases they have zero mean and

    Var(MS_T) = sum_{p<q} W_p W_q (|S(w_p - w_q)|^2 + |S(w_p + w_q)|^2) / 2
                + c sum_p W_p^2 |S(2 w_p)|^2                (c = 1/8 paper, 1/4 Gaussian)
                [+ sum_p W_p^2 / 4                           Gaussian amplitudes only],

the last term being the realisation-to-realisation spread of ``|a_p|^2``
(exponentially distributed for Gaussian amplitudes, fixed in the paper's
synthesis).  With equally spaced wavenumbers every ``w_p - w_q`` is a multiple
of ``V dOmega``: the paper's track is periodic with period ``2 pi / dOmega``
(about 920 m) and the cross terms vanish when the analysed length is a whole
number of periods.  The RMS spread is ``std(MS_T) / (2 RMS)`` to first order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from damperwatch.experiments.ensemble import Condition, SeedStatistics
from damperwatch.experiments.settings import ReproductionSettings
from damperwatch.experiments.tables import Table, markdown_table
from damperwatch.simulators.dofs import POINTS
from damperwatch.simulators.frequency_response import track_response
from damperwatch.simulators.simulate import kmh_to_ms, simulate, steady_state_rms
from damperwatch.simulators.track import TrackSettings, synthesise

__all__ = [
    "LONG_TRACK_LENGTH",
    "MANY_REALISATIONS",
    "RecordLength",
    "compute",
    "mean_square_spread",
    "output_weights",
    "realisation_rms",
    "track_period",
    "window_gain",
]

#: Track length [m] of the record-length study: four periods of the paper's track.
LONG_TRACK_LENGTH = 4000.0
#: Gaussian realisations whose closed-form RMS gives the seed-to-seed spread.
MANY_REALISATIONS = 2000
#: Point shown in the record-length figure (the critical point at 140 km/h).
SHOWN_POINT = "B21"


def track_period(track: TrackSettings) -> float:
    """Period ``2 pi / dOmega`` [m] of a track synthesised with equally spaced wavenumbers.

    Parameters
    ----------
    track : TrackSettings
        Track settings with equally spaced wavenumbers.
    """
    w = track.wavenumbers
    return 2 * math.pi / (w[1] - w[0])


def window_gain(omega: np.ndarray, n: int, dt: float) -> np.ndarray:
    """``|S(omega)|``: magnitude of the average of ``exp(i omega t)`` over n samples.

    Parameters
    ----------
    omega : ndarray
        Angular frequency [rad/s].
    n : int
        Number of samples of the window.
    dt : float
        Sample step [s].
    """
    half = 0.5 * np.asarray(omega, dtype=float) * dt
    with np.errstate(invalid="ignore", divide="ignore"):
        gain = np.abs(np.sin(n * half) / (n * np.sin(half)))
    return np.where(np.abs(np.sin(half)) < 1e-15, 1.0, gain)


def mean_square_spread(weights: np.ndarray, omega: np.ndarray, n: int | np.ndarray,
                       dt: float, gaussian: bool) -> tuple[np.ndarray, np.ndarray]:
    """Standard deviation over realisations of a record's mean square.

    Parameters
    ----------
    weights : ndarray, shape (P, k)
        ``W_p = E|Y_p|^2`` per component and output [(m/s^2)^2].
    omega : ndarray, shape (P,)
        Component angular frequencies [rad/s].
    n : int or ndarray of int, shape (m,)
        Analysed samples (one or several window lengths).
    dt : float
        Sample step [s].
    gaussian : bool
        Gaussian amplitudes (adds the realisation term) or fixed (paper).

    Returns
    -------
    window : ndarray, shape (k,) or (m, k)
        Standard deviation [(m/s^2)^2] of the finite-window cross terms, per window.
    realisation : ndarray, shape (k,)
        Standard deviation [(m/s^2)^2] of the realisation term (zero for fixed
        amplitudes); it adds to ``window`` in quadrature.
    """
    W = np.asarray(weights, dtype=float)
    omega = np.asarray(omega, dtype=float)
    p, q = np.triu_indices(omega.size, k=1)
    products = W[p] * W[q] / 2  # (pairs, k)
    window = []
    for length in np.atleast_1d(n):
        pairs = (window_gain(omega[p] - omega[q], int(length), dt) ** 2
                 + window_gain(omega[p] + omega[q], int(length), dt) ** 2) @ products
        diagonal = (0.25 if gaussian else 0.125) * (
            window_gain(2 * omega, int(length), dt) ** 2 @ W**2)
        window.append(np.sqrt(pairs + diagonal))
    realisation = np.sqrt(0.25 * np.sum(W**2, axis=0)) if gaussian else np.zeros(W.shape[1])
    return (window[0] if np.ndim(n) == 0 else np.array(window)), realisation


def output_weights(condition: Condition) -> tuple[np.ndarray, np.ndarray]:
    """``W_p = |H(Omega_p)|^2 U_p^2`` at ``POINTS`` and ``omega_p = V Omega_p``.

    Parameters
    ----------
    condition : Condition
        The operating point (speed, dampers, bogie, track).

    Returns
    -------
    weights : ndarray, shape (P, 5)
        [(m/s^2)^2].
    omega : ndarray, shape (P,)
        [rad/s].
    """
    t = condition.track
    v = kmh_to_ms(condition.speed_kmh)
    vertical, _ = track_response(t.wavenumbers, v, condition.params, condition.damper)
    return np.abs(vertical) ** 2 * (t.amplitudes**2)[:, None], v * t.wavenumbers


def realisation_rms(condition: Condition, seeds) -> np.ndarray:
    """Closed-form steady-state RMS of many track realisations, without records.

    The same as :func:`~damperwatch.simulators.steady_state_rms` per seed, with
    the frequency response computed once for all seeds.

    Parameters
    ----------
    condition : Condition
        The operating point (speed, dampers, bogie, track).
    seeds : iterable of int
        Track seeds, one realisation each.

    Returns
    -------
    ndarray, shape (n_seeds, 5)
        [m/s^2] at ``POINTS``.
    """
    t = condition.track
    vertical, cross = track_response(t.wavenumbers, kmh_to_ms(condition.speed_kmh),
                                     condition.params, condition.damper)
    out = []
    for seed in seeds:
        profile = synthesise(t, seed)
        Y = vertical * profile.vertical[:, None] + cross * profile.cross_level[:, None]
        out.append(np.sqrt(0.5 * np.sum(np.abs(Y) ** 2, axis=0)))
    return np.array(out)


@dataclass(frozen=True)
class RecordLength:
    """Result of the closed-form-versus-records study.

    Attributes
    ----------
    condition : Condition
        Healthy bogie at the reference speed on the run's track.
    closed : ndarray, shape (5,)
        Closed-form RMS [m/s^2].
    stats : dict of str to SeedStatistics
        The run's records of ``condition``.
    predicted : dict of str to (ndarray, ndarray)
        Per synthesis, predicted RMS spread [m/s^2] from the window and from the
        realisation at the run's record length.
    period : float
        Track period [m].
    lengths : ndarray, shape (m,)
        Analysed lengths of the long-record study [m].
    measured_long : dict of str to ndarray, shape (m,)
        Std over seeds of ``100 (RMS_L / RMS_ref - 1)`` at ``SHOWN_POINT`` [%]:
        reference the closed form; for ``"gaussian window"`` the record's own
        realisation.
    predicted_long : dict of str to ndarray, shape (m,)
        The same, predicted [%].
    realisation_percent : float
        Predicted Gaussian realisation spread at ``SHOWN_POINT`` [%].
    n_seeds : int
    many : ndarray, shape (n_many, 5) or (0, 5)
        Closed-form RMS [m/s^2] of many Gaussian realisations (no records needed):
        the seed-to-seed spread to a precision the records cannot give.
    """

    condition: Condition
    closed: np.ndarray
    stats: dict
    predicted: dict
    period: float
    lengths: np.ndarray
    measured_long: dict
    predicted_long: dict
    realisation_percent: float
    n_seeds: int
    many: np.ndarray

    def tables(self) -> list[Table]:
        """Per-point agreement at the run's record length, and the long-record spread."""
        rows = []
        for i, p in enumerate(POINTS):
            c = float(self.closed[i])
            row = {"point": p, "rms_closed_form_m_s2": c}
            for name, s in self.stats.items():
                window, real = self.predicted[name]
                row[f"{name}_records_mean_minus_closed_form_percent"] = 100 * (
                    np.mean(s.rms[:, i]) / c - 1)
                row[f"{name}_records_std_percent"] = 100 * np.std(s.rms[:, i], ddof=1) / c
                row[f"{name}_predicted_std_percent"] = 100 * math.hypot(window[i], real[i]) / c
                if name == "gaussian":
                    row["gaussian_realisations_std_percent"] = 100 * np.std(
                        s.realisation_rms[:, i], ddof=1) / c
                    row["gaussian_realisations_predicted_std_percent"] = 100 * real[i] / c
                    own = 100 * (s.rms[:, i] / s.realisation_rms[:, i] - 1)
                    row["gaussian_records_vs_own_realisation_std_percent"] = float(
                        np.std(own, ddof=1))
                    row["window_predicted_std_percent"] = 100 * window[i] / c
                    if len(self.many):
                        many = 100 * (self.many[:, i] / c - 1)
                        row["n_many_realisations"] = len(many)
                        row["many_realisations_mean_minus_closed_form_percent"] = float(
                            np.mean(many))
                        row["many_realisations_std_percent"] = float(np.std(many, ddof=1))
                        row["many_realisations_p05_percent"] = float(np.percentile(many, 5))
                        row["many_realisations_p95_percent"] = float(np.percentile(many, 95))
            row["analysed_length_m"] = next(iter(self.stats.values())).analysed_length
            row["track_period_m"] = self.period
            rows.append(row)
        long = [{"analysed_length_m": float(L), "point": SHOWN_POINT,
                 **{f"{k.replace(' ', '_')}_measured_std_percent": float(v[j])
                    for k, v in self.measured_long.items()},
                 **{f"{k.replace(' ', '_')}_predicted_std_percent": float(v[j])
                    for k, v in self.predicted_long.items()}}
                for j, L in enumerate(self.lengths)]
        return [
            Table("agreement_closed_form_vs_records", "Closed form versus records: bias and "
                  "spread, measured and predicted", rows),
            Table("record_length_spread", f"Spread of the record RMS at {SHOWN_POINT} versus "
                  "analysed length", long),
        ]

    def plot(self, folder: str) -> str:
        """Write ``record_length.png``; return its path.

        Parameters
        ----------
        folder : str
            Existing folder to write the figure into.
        """
        from damperwatch.experiments.plotting import new_figure, save

        fig, axes = new_figure(1, 2, size=(12.0, 4.8))
        styles = {"paper": "tab:blue", "gaussian": "tab:red", "gaussian window": "tab:green"}
        labels = {"paper": "paper synthesis, record vs closed form",
                  "gaussian": "gaussian synthesis, record vs ensemble closed form",
                  "gaussian window": "gaussian, record vs its own realisation"}
        for ax, names in zip(axes[0], (("paper",), ("gaussian", "gaussian window"))):
            for name in names:
                if name not in self.measured_long:
                    continue
                ax.plot(self.lengths, self.predicted_long[name], color=styles[name], lw=1.2,
                        label=f"{labels[name]}: predicted")
                ax.plot(self.lengths, self.measured_long[name], ".", ms=3,
                        color=styles[name], label=f"measured, {self.n_seeds} seeds")
            for k in range(1, int(self.lengths[-1] // self.period) + 1):
                ax.axvline(k * self.period, color="0.5", ls=":", lw=0.8)
            ax.axvline(next(iter(self.stats.values())).analysed_length, color="black",
                       lw=0.8, ls="--", label="analysed length of a 2 km record")
            ax.set_yscale("log")
            ax.set_xlabel("analysed record length [m]")
            ax.set_ylabel(f"std of RMS at {SHOWN_POINT} over seeds [%]")
            ax.legend(fontsize=7, loc="upper right")
        if "gaussian" in self.measured_long:
            axes[0, 1].axhline(self.realisation_percent, color="tab:red", ls="--", lw=0.8)
        axes[0, 0].set_title(f"(a) paper synthesis; dotted: multiples of the period "
                             f"{self.period:.0f} m")
        axes[0, 1].set_title("(b) gaussian synthesis; dashed: realisation spread")
        return save(fig, folder, "record_length")

    def markdown(self) -> str:
        """Report section."""
        rows = []
        table = self.tables()[0].rows
        root_n = math.sqrt(self.n_seeds)
        for row in table:
            cells = [row["point"], row["rms_closed_form_m_s2"]]
            for name in self.stats:
                std = row[f"{name}_records_std_percent"]
                cells += [f"{row[f'{name}_records_mean_minus_closed_form_percent']:+.3f} ± "
                          f"{std / root_n:.3f}",
                          f"{std:.3f} ({row[f'{name}_predicted_std_percent']:.3f})"]
            if "n_many_realisations" in row:
                cells += [f"{row['many_realisations_mean_minus_closed_form_percent']:+.2f}",
                          f"{row['many_realisations_std_percent']:.2f} "
                          f"({row['gaussian_realisations_predicted_std_percent']:.2f})",
                          f"{row['many_realisations_p05_percent']:+.1f} / "
                          f"{row['many_realisations_p95_percent']:+.1f}"]
            rows.append(cells)
        header = ["point", "closed form [m/s²]"]
        for name in self.stats:
            header += [f"{name} records: mean - closed [%] ± s.e.",
                       f"{name} records: std [%] (predicted)"]
        a = table[0]
        if "n_many_realisations" in a:
            n = a["n_many_realisations"]
            header += [f"{n} gaussian realisations: mean - closed [%]",
                       "std [%] (predicted)", "5 / 95 percentile [%]"]
        i = POINTS.index(SHOWN_POINT)
        shown = table[i]
        why = (
            f"Why they differ. With the paper's synthesis every realisation has exactly the "
            f"closed-form RMS; a record differs from it only through the cross terms between "
            f"neighbouring spectral components, which do not average out over a finite record. "
            f"The paper's track is periodic ({self.period:.0f} m), so these terms vanish when the "
            f"analysed length is a whole number of periods; the {a['analysed_length_m']:.0f} m "
            f"analysed here are {a['analysed_length_m'] / self.period:.3f} periods, hence the "
            f"small predicted spread ({shown['paper_predicted_std_percent']:.3f} % at "
            f"{SHOWN_POINT}; figure, left).")
        if "gaussian" in self.stats:
            why += (
                f" Gaussian amplitudes add a realisation-to-realisation spread of "
                f"{shown['gaussian_realisations_predicted_std_percent']:.1f} % (predicted, "
                f"{SHOWN_POINT}), which dominates; the finite-record part is the same as for the "
                f"paper's synthesis "
                f"({shown['gaussian_records_vs_own_realisation_std_percent']:.3f} % measured "
                f"against each record's own realisation). A mean over "
                f"{self.n_seeds} seeds is therefore only known to about "
                f"{shown['gaussian_predicted_std_percent'] / root_n:.1f} % (s.e.).")
        return "\n\n".join([
            "## Closed form versus time-domain records",
            "![record length](record_length.png)",
            why,
            f"Healthy bogie at {self.condition.speed_kmh:g} km/h, {self.n_seeds} seeds, analysed "
            f"length {a['analysed_length_m']:.0f} m of a {self.condition.track.length:g} m "
            f"track; the paper's track is periodic with period {self.period:.1f} m.",
            markdown_table(header, rows),
        ])


def _long_study(settings: ReproductionSettings, condition: Condition, closed: np.ndarray,
                lengths: np.ndarray) -> tuple[dict, dict, float]:
    i = POINTS.index(SHOWN_POINT)
    measured, predicted, realisation = {}, {}, 0.0
    for synthesis in settings.syntheses:
        track = replace(condition.track, synthesis=synthesis, length=LONG_TRACK_LENGTH)
        cond = replace(condition, track=track)
        v = kmh_to_ms(cond.speed_kmh)
        vs_closed, vs_own = [], []
        for seed in settings.seeds:
            profile = synthesise(track, seed)
            record = simulate(cond.speed_kmh, cond.damper, cond.params, profile, fs=settings.fs)
            acc = record.analysed()[i]
            n = (lengths / v * record.fs).astype(int)
            ms = np.cumsum(acc**2)[n - 1] / n
            vs_closed.append(100 * (np.sqrt(ms) / closed[i] - 1))
            own = steady_state_rms(profile, cond.speed_kmh, cond.damper, cond.params)[
                SHOWN_POINT]
            vs_own.append(100 * (np.sqrt(ms) / own - 1))
        weights, omega = output_weights(cond)
        spread, real = mean_square_spread(weights[:, i:i + 1], omega,
                                          (lengths / v * settings.fs).astype(int),
                                          1 / settings.fs, synthesis == "gaussian")
        window = spread[:, 0] / (2 * closed[i] ** 2) * 100
        real = float(real[0]) / (2 * closed[i] ** 2) * 100
        measured[synthesis] = np.std(vs_closed, axis=0, ddof=1)
        predicted[synthesis] = np.hypot(window, real)
        if synthesis == "gaussian":
            measured["gaussian window"] = np.std(vs_own, axis=0, ddof=1)
            predicted["gaussian window"] = window
            realisation = real
    return measured, predicted, realisation


def compute(settings: ReproductionSettings,
            stats: dict[tuple[str, str], SeedStatistics], key: str = "figure6"
            ) -> RecordLength:
    """The study on the healthy reference condition (records of ``key``).

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    stats : dict of (str, str) to SeedStatistics
        Per-seed record results of the run, keyed by (condition key, synthesis).
    key : str
        Key of the condition whose records are studied.
    """
    from damperwatch.experiments.ensemble import closed_form

    condition = Condition("record length", settings.speed_kmh, params=settings.params,
                          track=settings.track)
    closed = closed_form(condition)
    weights, omega = output_weights(condition)
    chosen = {s: stats[(key, s)] for s in settings.syntheses}
    predicted = {}
    for name, s in chosen.items():
        n = round(s.analysed_length / kmh_to_ms(settings.speed_kmh) * settings.fs)
        window, real = mean_square_spread(weights, omega, n, 1 / settings.fs,
                                          name == "gaussian")
        predicted[name] = (window / (2 * closed), real / (2 * closed))
    period = track_period(settings.track)
    lead = settings.track.length - next(iter(chosen.values())).analysed_length
    lengths = np.linspace(50.0, LONG_TRACK_LENGTH - lead - 1.0, 300 if not settings.quick
                          else 60)
    measured_long, predicted_long, realisation = _long_study(settings, condition, closed,
                                                             lengths)
    many = np.empty((0, len(POINTS)))
    if "gaussian" in settings.syntheses:
        n_many = 200 if settings.quick else MANY_REALISATIONS
        many = realisation_rms(replace(condition, track=settings.track_for("gaussian")),
                               range(settings.first_seed, settings.first_seed + n_many))
    return RecordLength(condition, closed, chosen, predicted, period, lengths, measured_long,
                        predicted_long, realisation, settings.n_seeds, many)
