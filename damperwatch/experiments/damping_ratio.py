"""Figure 8: all four dampers reduced together, damping ratio zeta_b -> 0.75 zeta_b.

The damping ratio of eq. (45) is proportional to the sum of the four damping
constants, so the steps of Table 3 (0.95 ... 0.75 zeta_b) are reached by
giving every damper the same fraction 0.95 ... 0.75 of c_b.  Each step is
compared, at the same damping ratio, with one damper reduced alone (Figure 9).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.experiments.ensemble import (
    Condition,
    SeedStatistics,
    closed_form,
    increase_columns,
    rms_columns,
)
from damperwatch.experiments.settings import DAMPING_LEVELS, ReproductionSettings
from damperwatch.experiments.tables import Table, markdown_table
from damperwatch.simulators.dofs import CORNERS, POINTS
from damperwatch.simulators.parameters import BogieParameters, DamperState

__all__ = ["RATIO_STEPS", "DampingRatio", "compute", "conditions", "uniform_damper"]

#: Damping ratio steps of Table 3, as fractions of zeta_b: one damper at
#: 1, 0.8, ... 0 of c_b removes a quarter of that loss from eq. (45).
RATIO_STEPS: tuple[float, ...] = tuple(1 - (1 - f) / 4 for f in DAMPING_LEVELS)


def uniform_damper(ratio_fraction: float) -> DamperState:
    """All four dampers at ``ratio_fraction`` of c_b (zeta = ratio_fraction zeta_b).

    Parameters
    ----------
    ratio_fraction : float
        Damping of every damper as a fraction of c_b (0 to 1).
    """
    return DamperState(dict.fromkeys(CORNERS, ratio_fraction))


def _key(fraction: float) -> str:
    return f"figure8 {fraction:.4f}"


def conditions(settings: ReproductionSettings) -> list[Condition]:
    """One condition per damping ratio step at the reference speed.

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    """
    return [Condition(_key(f), settings.speed_kmh, uniform_damper(f), settings.params,
                      settings.track) for f in RATIO_STEPS]


@dataclass(frozen=True)
class DampingRatio:
    """Result of experiment 3.

    Attributes
    ----------
    fractions : ndarray, shape (6,)
        zeta / zeta_b (= c / c_b of every damper).
    ratios : ndarray, shape (6,)
        zeta from eq. (45) [-].
    closed : ndarray, shape (6, 5)
        Closed-form RMS [m/s^2].
    stats : dict of str to list of SeedStatistics
    speed_kmh : float
    """

    fractions: np.ndarray
    ratios: np.ndarray
    closed: np.ndarray
    stats: dict
    speed_kmh: float

    def _stats_at(self, j: int) -> dict:
        return {s: lst[j] for s, lst in self.stats.items()}

    def tables(self) -> list[Table]:
        """``figure8_damping_ratio``: one row per step and point."""
        rows = []
        for j, (f, z) in enumerate(zip(self.fractions, self.ratios)):
            for i, p in enumerate(POINTS):
                row = {"damping_ratio_over_zeta_b": float(f), "damping_ratio": float(z),
                       "damper_fraction_of_c_b": float(f), "point": p}
                row.update(rms_columns(self.closed[j, i], self._stats_at(j), i))
                row.update(increase_columns(self.closed[j, i], self.closed[0, i],
                                            self._stats_at(j), self._stats_at(0), i))
                rows.append(row)
        return [Table("figure8_damping_ratio", "All four dampers reduced together: RMS at "
                      f"{self.speed_kmh:g} km/h and increase over zeta_b", rows)]

    def plot(self, folder: str) -> str:
        """Write ``figure8_damping_ratio.png``; return its path.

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

        fig, axes = new_figure(1, 2, size=(11.0, 4.6))
        x = self.fractions
        for i, p in enumerate(POINTS):
            c = POINT_COLOURS[p]
            axes[0, 0].plot(x, self.closed[:, i], POINT_STYLES[p], color=c, label=p)
            axes[0, 1].plot(x, 100 * (self.closed[:, i] / self.closed[0, i] - 1),
                            POINT_STYLES[p], color=c, marker=".", label=p)
        for n, i in enumerate((0, 1, 3)):
            plot_records(axes[0, 0], x, self.stats, i, POINT_COLOURS[POINTS[i]],
                         offset=0.004, label=n == 0)
        axes[0, 0].set_ylabel("RMS acceleration [m/s²]")
        axes[0, 0].set_title(f"(a) RMS at {self.speed_kmh:g} km/h")
        axes[0, 1].set_ylabel("increase over ζ = ζ_b [%]")
        axes[0, 1].set_title("(b) increase, closed form")
        for ax in axes[0]:
            ax.set_xlabel("damping ratio ζ / ζ_b (all four dampers reduced) [-]")
            ax.invert_xaxis()
        axes[0, 0].legend(fontsize=8, ncol=2, loc="center right")
        axes[0, 1].legend(fontsize=8)
        return save(fig, folder, "figure8_damping_ratio")

    def markdown(self) -> str:
        """Report section."""
        rows = []
        for j, (f, z) in enumerate(zip(self.fractions, self.ratios)):
            cells = [f"{f:.2f}", f"{z:.4f}"]
            for i in range(len(POINTS)):
                inc = 100 * (self.closed[j, i] / self.closed[0, i] - 1)
                cells.append(f"{self.closed[j, i]:.3f} ({inc:+.1f} %)")
            rows.append(cells)
        return "\n\n".join([
            "## Figure 8: damping ratio reduced on all four dampers",
            "![Figure 8](figure8_damping_ratio.png)",
            "Closed-form RMS [m/s²] (increase over ζ_b) at each reference point:",
            markdown_table(["ζ/ζ_b", "ζ [-]", *POINTS], rows),
        ])


def compute(settings: ReproductionSettings,
            stats: dict[tuple[str, str], SeedStatistics]) -> DampingRatio:
    """Experiment 3 from the run's records.

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    stats : dict of (str, str) to SeedStatistics
        Per-seed record results of the run, keyed by (condition key, synthesis).
    """
    p: BogieParameters = settings.params
    conds = conditions(settings)
    return DampingRatio(
        fractions=np.array(RATIO_STEPS),
        ratios=np.array([p.damping_ratio(c.damper) for c in conds]),
        closed=np.array([closed_form(c) for c in conds]),
        stats={s: [stats[(c.key, s)] for c in conds] for s in settings.syntheses},
        speed_kmh=settings.speed_kmh,
    )
