"""Figures 9 and 10 and Table 3: one damper reduced (cases I-IV of Table 2).

Each case reduces one damper (11, 12, 21 or 22) to 0.8, 0.6, 0.4, 0.2 and 0 of
c_b, which lowers the damping ratio of eq. (45) by the steps of Table 3.
Figure 9 is the RMS at the frame points B11, B12, B21, B22, Figure 10 at the
centre B, both at the reference speed, with the increase over the healthy
bogie; the increase with all four dampers reduced to the same damping ratio
(Figure 8) is given beside it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.experiments.damping_ratio import uniform_damper
from damperwatch.experiments.ensemble import (
    Condition,
    SeedStatistics,
    closed_form,
    increase_columns,
    rms_columns,
)
from damperwatch.experiments.settings import (
    DAMPING_LEVELS,
    SINGLE_DAMPER_CASES,
    ReproductionSettings,
)
from damperwatch.experiments.tables import Table, markdown_table
from damperwatch.simulators.dofs import POINTS
from damperwatch.simulators.parameters import DamperState

__all__ = ["FRAME_POINTS", "SingleDamper", "compute", "conditions", "single_damper"]

#: Indices of B11, B12, B21, B22 in POINTS.
FRAME_POINTS = (1, 2, 3, 4)


def single_damper(corner: str, fraction: float) -> DamperState:
    """Damper ``corner`` at ``fraction`` of c_b, the other three healthy.

    Parameters
    ----------
    corner : str
        The reduced damper, one of ``CORNERS`` (``"11"``, ``"12"``, ``"21"``, ``"22"``).
    fraction : float
        Its damping as a fraction of c_b (0 to 1).
    """
    return DamperState({corner: fraction})


def _key(case: str, level: float) -> str:
    return f"figure9 {case} {level:.2f}"


def conditions(settings: ReproductionSettings) -> list[Condition]:
    """Every case and level at the reference speed (level 1 is the healthy bogie).

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    """
    return [Condition(_key(case, f), settings.speed_kmh, single_damper(corner, f),
                      settings.params, settings.track)
            for case, corner in SINGLE_DAMPER_CASES.items() for f in DAMPING_LEVELS]


@dataclass(frozen=True)
class SingleDamper:
    """Result of experiments 4 and 5.

    Attributes
    ----------
    levels : ndarray, shape (6,)
        Remaining fraction of c_b of the reduced damper.
    ratios : ndarray, shape (4, 6)
        Damping ratio of eq. (45) per case and level [-].
    zeta_b : float
        Damping ratio of the healthy bogie [-].
    closed : ndarray, shape (4, 6, 5)
        Closed-form RMS [m/s^2] per case, level, point.
    uniform_closed : ndarray, shape (6, 5)
        Closed-form RMS with all four dampers at the same damping ratio [m/s^2].
    stats : dict of str to list of list of SeedStatistics
        ``stats[synthesis][case][level]``.
    speed_kmh : float
    """

    levels: np.ndarray
    ratios: np.ndarray
    zeta_b: float
    closed: np.ndarray
    uniform_closed: np.ndarray
    stats: dict
    speed_kmh: float

    @property
    def cases(self) -> list[str]:
        """Case names I-IV."""
        return list(SINGLE_DAMPER_CASES)

    def _stats_at(self, c: int, j: int) -> dict:
        return {s: lst[c][j] for s, lst in self.stats.items()}

    def _rows(self, points: tuple[int, ...]) -> list[dict]:
        rows = []
        for c, (case, corner) in enumerate(SINGLE_DAMPER_CASES.items()):
            for j, f in enumerate(self.levels):
                for i in points:
                    row = {"case": case, "damper": corner, "damper_fraction_of_c_b": float(f),
                           "damping_ratio": float(self.ratios[c, j]),
                           "damping_ratio_over_zeta_b": float(self.ratios[c, j] / self.zeta_b),
                           "point": POINTS[i]}
                    row.update(rms_columns(self.closed[c, j, i], self._stats_at(c, j), i))
                    row.update(increase_columns(self.closed[c, j, i], self.closed[c, 0, i],
                                                self._stats_at(c, j), self._stats_at(c, 0), i))
                    row["increase_all_four_reduced_closed_form_percent"] = 100 * (
                        self.uniform_closed[j, i] / self.uniform_closed[0, i] - 1)
                    rows.append(row)
        return rows

    def tables(self) -> list[Table]:
        """Table 3, Figure 9 (frame points) and Figure 10 (centre)."""
        table3 = [{"case": case, "damper": corner, "damper_fraction_of_c_b": float(f),
                   "damping_ratio": float(self.ratios[c, j]),
                   "damping_ratio_over_zeta_b": float(self.ratios[c, j] / self.zeta_b)}
                  for c, (case, corner) in enumerate(SINGLE_DAMPER_CASES.items())
                  for j, f in enumerate(self.levels)]
        return [
            Table("table3_damping_ratio", "Damping ratio of eq. (45) with one damper reduced",
                  table3),
            Table("figure9_single_damper_frame", "One damper reduced: RMS at B11, B12, B21, "
                  f"B22 at {self.speed_kmh:g} km/h and increase over c_b",
                  self._rows(FRAME_POINTS)),
            Table("figure10_single_damper_centre", "One damper reduced: RMS at B at "
                  f"{self.speed_kmh:g} km/h and increase over c_b", self._rows((0,))),
        ]

    def largest_rises(self, c: int, j: int = -1) -> list[tuple[str, float]]:
        """Frame points of case ``c`` at level ``j`` by decreasing closed-form increase [%].

        Parameters
        ----------
        c : int
            Index of the case in ``SINGLE_DAMPER_CASES`` (0 for case I, damper 11).
        j : int
            Index of the damping level in ``levels``; -1 is the lowest.
        """
        inc = [(POINTS[i], 100 * (self.closed[c, j, i] / self.closed[c, 0, i] - 1))
               for i in FRAME_POINTS]
        return sorted(inc, key=lambda t: -t[1])

    def plot(self, folder: str) -> list[str]:
        """Write ``figure9_single_damper_frame.png`` and ``figure10_single_damper_centre.png``.

        Parameters
        ----------
        folder : str
            Existing folder to write the figures into.
        """
        from damperwatch.experiments.plotting import (
            POINT_COLOURS,
            POINT_STYLES,
            new_figure,
            plot_records,
            save,
        )

        x = self.levels
        fig, axes = new_figure(2, 4, size=(15.0, 7.5), sharey="row")
        for c, (case, corner) in enumerate(SINGLE_DAMPER_CASES.items()):
            top, bottom = axes[0, c], axes[1, c]
            for i in FRAME_POINTS:
                p = POINTS[i]
                top.plot(x, self.closed[c, :, i], POINT_STYLES[p], color=POINT_COLOURS[p],
                         label=p)
                plot_records(top, x, {s: lst[c] for s, lst in self.stats.items()}, i,
                             POINT_COLOURS[p], offset=0.02, label=i == 1)
                bottom.plot(x, 100 * (self.closed[c, :, i] / self.closed[c, 0, i] - 1),
                            POINT_STYLES[p], marker=".", color=POINT_COLOURS[p], label=p)
            top.set_title(f"case {case}: damper {corner} reduced")
            bottom.set_xlabel(f"damping of damper {corner}, c / c_b [-]")
        axes[0, 0].set_ylabel(f"RMS at {self.speed_kmh:g} km/h [m/s²]")
        axes[1, 0].set_ylabel("increase over c_b, closed form [%]")
        axes[0, 0].legend(fontsize=7)
        axes[1, 0].legend(fontsize=8)
        for ax in axes.flat:
            ax.set_xlim(1.05, -0.05)
        frame = save(fig, folder, "figure9_single_damper_frame")

        fig, axes = new_figure(1, 2, size=(11.0, 4.6))
        colours = dict(zip(self.cases, ("tab:blue", "tab:cyan", "tab:red", "tab:orange")))
        for c, (case, corner) in enumerate(SINGLE_DAMPER_CASES.items()):
            style = "-" if case in ("I", "III") else "--"
            axes[0, 0].plot(x, self.closed[c, :, 0], style, color=colours[case],
                            label=f"case {case} (damper {corner})")
            axes[0, 1].plot(x, 100 * (self.closed[c, :, 0] / self.closed[c, 0, 0] - 1), style,
                            marker=".", color=colours[case], label=f"case {case}")
            if case in ("I", "III"):
                plot_records(axes[0, 0], x, {s: lst[c] for s, lst in self.stats.items()}, 0,
                             colours[case], offset=0.02, label=c == 0)
        axes[0, 0].plot(x, self.uniform_closed[:, 0], ":", color="black",
                        label="all four reduced, same ζ")
        axes[0, 1].plot(x, 100 * (self.uniform_closed[:, 0] / self.uniform_closed[0, 0] - 1),
                        ":", color="black", label="all four reduced, same ζ")
        axes[0, 0].set_ylabel(f"RMS at B, {self.speed_kmh:g} km/h [m/s²]")
        axes[0, 1].set_ylabel("increase over c_b, closed form [%]")
        for ax in axes[0]:
            ax.set_xlabel("damping of the reduced damper, c / c_b [-]")
            ax.set_xlim(1.05, -0.05)
            ax.legend(fontsize=8)
        axes[0, 0].set_title("(a) RMS at the bogie centre B (records: cases I, III)")
        axes[0, 1].set_title("(b) increase at B; ζ / ζ_b = 1 - (1 - c / c_b) / 4")
        centre = save(fig, folder, "figure10_single_damper_centre")
        return [frame, centre]

    def markdown(self) -> str:
        """Report sections for Table 3, Figure 9 and Figure 10."""
        t3 = markdown_table(["c / c_b of one damper", "ζ [-]", "ζ / ζ_b"],
                            [[f"{f:.1f}", float(self.ratios[0, j]),
                              float(self.ratios[0, j] / self.zeta_b)]
                             for j, f in enumerate(self.levels)], digits=4)
        rows9 = []
        for c, (case, corner) in enumerate(SINGLE_DAMPER_CASES.items()):
            for j, f in enumerate(self.levels[1:], start=1):
                rows9.append([case, corner, f"{f:.1f}", *[
                    f"{self.closed[c, j, i]:.3f} ({100 * (self.closed[c, j, i] / self.closed[c, 0, i] - 1):+.1f} %)"  # noqa: E501
                    for i in FRAME_POINTS]])
        rises = "\n".join(
            f"- case {case} (damper {corner} at 0): " + ", ".join(
                f"{p} {inc:+.1f} %" for p, inc in self.largest_rises(c))
            for c, (case, corner) in enumerate(SINGLE_DAMPER_CASES.items()))
        rows10 = []
        for j, f in enumerate(self.levels):
            cells = [f"{f:.1f}", f"{self.ratios[0, j] / self.zeta_b:.2f}"]
            for c in range(len(self.cases)):
                inc = 100 * (self.closed[c, j, 0] / self.closed[c, 0, 0] - 1)
                cells.append(f"{self.closed[c, j, 0]:.3f} ({inc:+.1f} %)")
            inc = 100 * (self.uniform_closed[j, 0] / self.uniform_closed[0, 0] - 1)
            cells.append(f"{self.uniform_closed[j, 0]:.3f} ({inc:+.1f} %)")
            rows10.append(cells)
        return "\n\n".join([
            "## Table 3: damping ratio with one damper reduced",
            f"ζ_b = {self.zeta_b:.4f} (eq. 45, Table 1); the same in every case:", t3,
            "## Figure 9: one damper reduced, frame points",
            "![Figure 9](figure9_single_damper_frame.png)",
            f"Closed-form RMS [m/s²] at {self.speed_kmh:g} km/h (increase over c_b):",
            markdown_table(["case", "damper", "c / c_b", *[POINTS[i] for i in FRAME_POINTS]],
                           rows9),
            "Frame points by decreasing rise, damper failed completely:", rises,
            "## Figure 10: one damper reduced, centre point B",
            "![Figure 10](figure10_single_damper_centre.png)",
            "Closed-form RMS at B [m/s²] (increase over c_b), per case and with all four "
            "dampers reduced to the same damping ratio:",
            markdown_table(["c / c_b", "ζ / ζ_b", *[f"case {c}" for c in self.cases],
                            "all four"], rows10),
        ])


def compute(settings: ReproductionSettings,
            stats: dict[tuple[str, str], SeedStatistics]) -> SingleDamper:
    """Experiments 4 and 5 from the run's records.

    Parameters
    ----------
    settings : ReproductionSettings
        The run's settings.
    stats : dict of (str, str) to SeedStatistics
        Per-seed record results of the run, keyed by (condition key, synthesis).
    """
    p = settings.params
    conds = conditions(settings)  # case-major, DAMPING_LEVELS within a case
    n = len(DAMPING_LEVELS)
    closed = np.array([closed_form(c) for c in conds]).reshape(len(SINGLE_DAMPER_CASES), n, -1)
    ratios = np.array([p.damping_ratio(c.damper) for c in conds]).reshape(-1, n)
    uniform = [closed_form(Condition("uniform", settings.speed_kmh,
                                     uniform_damper(1 - (1 - f) / 4), p, settings.track))
               for f in DAMPING_LEVELS]
    return SingleDamper(
        levels=np.array(DAMPING_LEVELS),
        ratios=ratios,
        zeta_b=p.damping_ratio(),
        closed=closed,
        uniform_closed=np.array(uniform),
        stats={s: [[stats[(_key(case, f), s)] for f in DAMPING_LEVELS]
                   for case in SINGLE_DAMPER_CASES] for s in settings.syntheses},
        speed_kmh=settings.speed_kmh,
    )
