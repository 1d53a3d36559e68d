"""Results that depend on choices the paper leaves open: track per wheel, J_w, L0.

* ``track_factor``: the track under each wheel has ``track_factor * k_r`` and
  ``track_factor * c_r`` (text: 2; printed eq. 17-18 partly 1).
* ``J_w``: the wheelset roll inertia is not in Table 1 (default 700 kg m^2).
  With equal dampers nothing rolls, so it cannot matter for a healthy bogie.
* ``L0``: the smoothing length of eq. (44).  It does not enter the closed form;
  it only moves the start of the analysed part of a record, and with it how
  well the analysed length matches whole periods of the paper's track.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from damperwatch.experiments.ensemble import Condition, SeedStatistics, closed_form, rms_columns
from damperwatch.experiments.record_length import (
    mean_square_spread,
    output_weights,
    track_period,
)
from damperwatch.experiments.settings import ReproductionSettings
from damperwatch.experiments.tables import Table, markdown_table
from damperwatch.simulators.dofs import POINTS
from damperwatch.simulators.parameters import DamperState
from damperwatch.simulators.simulate import kmh_to_ms, lead_in_time

__all__ = [
    "FAILED",
    "JW_VALUES",
    "L0_VALUES",
    "TRACK_FACTORS",
    "OpenChoices",
    "compute",
    "conditions",
]

#: Values tried for each open choice (the default first).
TRACK_FACTORS = (2.0, 1.0)
JW_VALUES = (700.0, 350.0, 1400.0)
L0_VALUES = (100.0, 0.0, 50.0, 200.0)
#: The faulty state used to test the choices on a fault signature: damper 11 failed.
FAILED = DamperState({"11": 0.0})


def _l0_key(value: float) -> str:
    return f"L0 {value:g}"


def conditions(settings: ReproductionSettings) -> list[Condition]:
    """Healthy bogie at the reference speed for every smoothing length.

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    """
    return [Condition(_l0_key(L0), settings.speed_kmh, params=settings.params,
                      track=replace(settings.track, smoothing_length=L0)) for L0 in L0_VALUES]


@dataclass(frozen=True)
class OpenChoices:
    """Result of the sensitivity study.

    Attributes
    ----------
    closed_rows : list of dict
        Closed-form rows for ``track_factor`` and ``J_w``.
    l0_rows : list of dict
        Time-domain rows for ``L0``.
    speed_kmh : float
    """

    closed_rows: list
    l0_rows: list
    speed_kmh: float

    def tables(self) -> list[Table]:
        """``open_choices_closed_form`` and ``open_choices_smoothing_length``."""
        return [
            Table("open_choices_closed_form", "Track per wheel and J_w: closed-form RMS at "
                  f"{self.speed_kmh:g} km/h and change from the default", self.closed_rows),
            Table("open_choices_smoothing_length", "Smoothing length L0: records at "
                  f"{self.speed_kmh:g} km/h", self.l0_rows),
        ]

    def largest_change(self, choice: str, damper: str) -> float:
        """Largest |change from the default| [%] over points and values of a choice.

        Parameters
        ----------
        choice : str
            The open choice: ``"track_factor"`` or ``"J_w"``.
        damper : str
            Damper state label of the rows (``"none"`` for the healthy bogie, else the
            failed corner).
        """
        return max(abs(r["change_from_default_percent"]) for r in self.closed_rows
                   if r["choice"] == choice and r["damper_state"] == damper)

    def markdown(self) -> str:
        """Report section."""
        rows = []
        for r in self.closed_rows:
            if r["point"] in ("B11", "B22") and r["value"] != r["default"]:
                rows.append([r["choice"], f"{r['value']:g}", r["damper_state"], r["point"],
                             r["rms_closed_form_m_s2"], f"{r['change_from_default_percent']:+.3f}",
                             f"{r['increase_over_healthy_percent']:.2f}"])
        l0 = []
        syntheses = [s for s in ("paper", "gaussian")
                     if f"rms_{s}_records_mean_m_s2" in self.l0_rows[0]]
        for r in self.l0_rows:
            if r["point"] == "B21":
                cells = [f"{r['smoothing_length_m']:g}", f"{r['analysed_length_m']:.0f}",
                         f"{r['analysed_periods']:.3f}"]
                for s in syntheses:
                    cells.append(f"{r[f'rms_{s}_records_mean_m_s2']:.4f} ± "
                                 f"{r[f'rms_{s}_records_std_m_s2']:.4f}")
                cells.append(f"{r['paper_predicted_std_m_s2']:.4f}")
                l0.append(cells)
        return "\n\n".join([
            "## Choices the paper leaves open",
            f"Closed form at {self.speed_kmh:g} km/h (B11 and B22 shown; all points in the CSV):",
            markdown_table(["choice", "value", "dampers", "point", "RMS [m/s²]",
                            "change from default [%]", "increase over healthy [%]"], rows),
            "Smoothing length L0 (B21; closed form does not depend on it):",
            markdown_table(["L0 [m]", "analysed [m]", "periods",
                            *[f"{s} records [m/s²]" for s in syntheses],
                            "paper predicted std [m/s²]"], l0),
        ])


def _closed_rows(settings: ReproductionSettings) -> list[dict]:
    base = settings.params
    rows = []
    for choice, values in (("track_factor", TRACK_FACTORS), ("J_w", JW_VALUES)):
        for value in values:
            p = base.with_changes(**{choice: value})
            default = base.with_changes(**{choice: values[0]})
            for damper in (DamperState(), FAILED):
                rms = closed_form(Condition("", settings.speed_kmh, damper, p, settings.track))
                ref = closed_form(Condition("", settings.speed_kmh, damper, default,
                                            settings.track))
                healthy = closed_form(Condition("", settings.speed_kmh, DamperState(), p,
                                                settings.track))
                for i, point in enumerate(POINTS):
                    rows.append({
                        "choice": choice, "value": float(value), "default": float(values[0]),
                        "damper_state": damper.failed, "point": point,
                        "rms_closed_form_m_s2": float(rms[i]),
                        "change_from_default_percent": 100 * (rms[i] / ref[i] - 1),
                        "increase_over_healthy_percent": 100 * (rms[i] / healthy[i] - 1),
                    })
    return rows


def compute(settings: ReproductionSettings,
            stats: dict[tuple[str, str], SeedStatistics]) -> OpenChoices:
    """The sensitivity study from the run's records.

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    stats : dict of (str, str) to SeedStatistics
        Per-seed record results of the run, keyed by (condition key, synthesis).
    """
    rows = []
    period = track_period(settings.track)
    for cond in conditions(settings):
        per_synthesis = {s: stats[(cond.key, s)] for s in settings.syntheses}
        closed = closed_form(cond)
        analysed = next(iter(per_synthesis.values())).analysed_length
        v = kmh_to_ms(cond.speed_kmh)
        weights, omega = output_weights(cond)
        window, _ = mean_square_spread(weights, omega, round(analysed / v * settings.fs),
                                       1 / settings.fs, gaussian=False)
        for i, point in enumerate(POINTS):
            row = {"smoothing_length_m": cond.track.smoothing_length,
                   "lead_in_s": lead_in_time(cond.speed_kmh, cond.params, cond.damper,
                                             cond.track),
                   "analysed_length_m": analysed, "analysed_periods": analysed / period,
                   "point": point}
            row.update(rms_columns(closed[i], per_synthesis, i))
            row["paper_predicted_std_m_s2"] = float(window[i] / (2 * closed[i]))
            rows.append(row)
    return OpenChoices(_closed_rows(settings), rows, settings.speed_kmh)

