"""Figure 6: acceleration time histories of the healthy bogie at 140 km/h on QN1.

One record (paper synthesis, the run's first seed) is plotted at the five
reference points with its maximum and RMS after the lead-in; the table adds
the closed-form RMS and the mean and spread over all seeds for both syntheses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.experiments.ensemble import Condition, SeedStatistics, closed_form, rms_columns
from damperwatch.experiments.settings import ReproductionSettings
from damperwatch.experiments.tables import Table, markdown_table
from damperwatch.records import Record
from damperwatch.simulators.dofs import POINTS
from damperwatch.simulators.simulate import simulate
from damperwatch.simulators.track import synthesise

__all__ = ["Figure6", "compute", "conditions"]

KEY = "figure6"


def conditions(settings: ReproductionSettings) -> list[Condition]:
    """The one condition: healthy bogie at the reference speed.

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    """
    return [Condition(KEY, settings.speed_kmh, params=settings.params, track=settings.track)]


@dataclass(frozen=True)
class Figure6:
    """Result of experiment 1.

    Attributes
    ----------
    record : Record
        The plotted record (paper synthesis, first seed), accelerations [m/s^2].
    closed : ndarray, shape (5,)
        Closed-form RMS [m/s^2].
    stats : dict of str to SeedStatistics
        Per synthesis.
    """

    record: Record
    closed: np.ndarray
    stats: dict

    def tables(self) -> list[Table]:
        """``figure6_max_rms``: one row per point."""
        rms, peak = self.record.rms(), self.record.peak()
        rows = []
        for i, point in enumerate(POINTS):
            row = {"point": point,
                   "rms_plotted_record_m_s2": rms[point],
                   "max_plotted_record_m_s2": peak[point]}
            row.update(rms_columns(self.closed[i], self.stats, i))
            for name, s in self.stats.items():
                row[f"max_{name}_records_mean_m_s2"] = float(np.mean(s.peak[:, i]))
                row[f"max_{name}_records_std_m_s2"] = float(np.std(s.peak[:, i], ddof=1))
            rows.append(row)
        return [Table("figure6_max_rms", "Maximum and RMS acceleration, healthy bogie at "
                      f"{self.record.speed_kmh:g} km/h (lead-in excluded)", rows)]

    def plot(self, folder: str) -> str:
        """Write ``figure6_time_histories.png``; return its path.

        Parameters
        ----------
        folder : str
            Existing folder to write the figure into.
        """
        from damperwatch.experiments.plotting import POINT_COLOURS, new_figure, save

        rec = self.record
        rms, peak = rec.rms(), rec.peak()
        fig, axes = new_figure(len(POINTS), 1, size=(9.0, 9.5), sharex=True)
        limit = 1.1 * max(peak.values())
        for ax, point in zip(axes[:, 0], POINTS):
            ax.plot(rec.time, rec.channel(point), lw=0.35, color=POINT_COLOURS[point])
            ax.axvspan(0, rec.analysis_start, color="0.85", zorder=0,
                       label="lead-in (excluded)")
            ax.set_ylim(-limit, limit)
            ax.set_ylabel(f"{point} [m/s²]")
            ax.text(0.99, 0.95, f"max {peak[point]:.2f} m/s²   RMS {rms[point]:.3f} m/s²",
                    transform=ax.transAxes, ha="right", va="top", fontsize=9,
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        axes[0, 0].legend(loc="upper left", fontsize=8)
        axes[-1, 0].set_xlabel("time [s]")
        meta = rec.metadata
        axes[0, 0].set_title(
            f"Healthy bogie, {rec.speed_kmh:g} km/h, QN1 track (σ = "
            f"{meta['track']['sigma'] * 1e3:.1f} mm, {meta['track']['synthesis']} synthesis, "
            f"seed {meta['seed']}): vertical acceleration")
        return save(fig, folder, "figure6_time_histories")

    def markdown(self) -> str:
        """Report section."""
        rms, peak = self.record.rms(), self.record.peak()
        rows = []
        for i, p in enumerate(POINTS):
            row = [p, peak[p], rms[p], self.closed[i]]
            for s in self.stats.values():
                row += [f"{s.rms[:, i].mean():.3f} ± {s.rms[:, i].std(ddof=1):.3f}",
                        f"{s.peak[:, i].mean():.2f} ± {s.peak[:, i].std(ddof=1):.2f}"]
            rows.append(row)
        header = ["point", "max, plotted [m/s²]", "RMS, plotted [m/s²]",
                  "RMS closed form [m/s²]"]
        for name in self.stats:
            header += [f"RMS {name} records [m/s²]", f"max {name} records [m/s²]"]
        return "\n\n".join([
            "## Figure 6: time histories, healthy bogie",
            "![Figure 6](figure6_time_histories.png)",
            f"Statistics after the lead-in (t > {self.record.analysis_start:.2f} s, shaded). "
            "Records: mean ± standard deviation over seeds.",
            markdown_table(header, rows),
        ])


def compute(settings: ReproductionSettings,
            stats: dict[tuple[str, str], SeedStatistics]) -> Figure6:
    """Experiment 1 from the run's records (and one record re-simulated for plotting).

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    stats : dict of (str, str) to SeedStatistics
        Per-seed record results of the run, keyed by (condition key, synthesis).
    """
    cond = conditions(settings)[0]
    profile = synthesise(settings.track_for("paper"), settings.first_seed)
    record = simulate(cond.speed_kmh, cond.damper, cond.params, profile, fs=settings.fs)
    return Figure6(record, closed_form(cond),
                   {s: stats[(KEY, s)] for s in settings.syntheses})
