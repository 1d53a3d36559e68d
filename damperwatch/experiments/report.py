"""Run every experiment and write the figures, the tables and ``report.md``.

All time-domain records of all experiments go through one pool of workers
(identical conditions are simulated once), then each experiment assembles its
result from the records and the closed form.  Nothing is written until
everything is computed, and every file is written atomically.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from damperwatch import __version__
from damperwatch.exceptions import DamperwatchError
from damperwatch.experiments import (
    damping_ratio,
    figure6,
    open_choices,
    record_length,
    single_damper,
    speed_sweep,
)
from damperwatch.experiments.ensemble import Condition, SeedStatistics, run_conditions
from damperwatch.experiments.settings import ReproductionSettings
from damperwatch.simulators.dofs import POINTS

__all__ = ["Reproduction", "check_output_folder", "reproduce"]

#: Experiment modules that contribute time-domain conditions.
_WITH_RECORDS = (figure6, speed_sweep, damping_ratio, single_damper, open_choices)

_COLUMNS = """\
Tables are CSV files beside this report, one per table, with the unit in every
column name (`_m_s2` = m/s², `_km_h` = km/h, `_percent`, `_m`, `_s`, `_Hz`).
`rms_closed_form_m_s2` is the closed-form steady-state RMS over the ensemble of
track realisations (`expected_rms`); for the paper's synthesis it is also the
closed form of every single realisation.  `rms_<synthesis>_records_mean/std` are
the mean and sample standard deviation over the seeds of time-domain records
(`simulate`, lead-in excluded); `rms_gaussian_realisations_*` the closed form of
each Gaussian record's own track realisation (`steady_state_rms`).  Percent
increases of records are computed seed by seed against the healthy record on
the same track, then averaged."""


def check_output_folder(folder: str | os.PathLike) -> Path:
    """Fail early, with a clear message, if ``folder`` cannot receive the output.

    The folder may exist (files in it are replaced) or not (it will be created,
    so its nearest existing parent must be a writable folder).

    Parameters
    ----------
    folder : str or os.PathLike
        The output folder to check.
    """
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise DamperwatchError(f"output folder {str(path)!r} is a file; give a folder name")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise DamperwatchError(
            f"cannot create output folder {str(path)!r}: {str(probe)!r} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise DamperwatchError(f"cannot write to output folder {str(path)!r}: "
                               f"{str(probe)!r} is not writable")
    return path


@dataclass(frozen=True)
class Reproduction:
    """Every experiment's result, ready to be written.

    Attributes
    ----------
    settings : ReproductionSettings
    results : dict
        ``{"figure6": Figure6, "figure7": SpeedSweep, "figure8": DampingRatio,
        "figures9_10": SingleDamper, "records": RecordLength, "open_choices": OpenChoices}``.
    n_records : int
        Time-domain records simulated.
    elapsed : float
        Computing time [s].
    """

    settings: ReproductionSettings
    results: dict
    n_records: int
    elapsed: float = field(default=0.0)

    def key_numbers(self) -> list[str]:
        """The headline results, one line each."""
        r = self.results
        sweep, fig8, single = r["figure7"], r["figure8"], r["figures9_10"]
        lines = ["Critical point (closed form): " + "; ".join(
            f"{a:g}-{b:g} km/h {c}" for a, b, c in sweep.critical_ranges())]
        lines.append("Front and rear points swap at " + (", ".join(
            f"{v:.1f} km/h ({side} higher above)" for v, side in sweep.swaps) or "no speed"))
        inc = 100 * (fig8.closed[-1] / fig8.closed[0] - 1)
        lines.append(f"All four dampers at 0.75 ζ_b, {fig8.speed_kmh:g} km/h: RMS increase "
                     + ", ".join(f"{p} {v:+.1f} %" for p, v in zip(
                         POINTS, inc)))
        for c, case in enumerate(single.cases):
            first, second = single.largest_rises(c)[:2]
            lines.append(f"Case {case} (damper {single_damper.SINGLE_DAMPER_CASES[case]} "
                         f"at 0): largest rises {first[0]} {first[1]:+.1f} %, "
                         f"{second[0]} {second[1]:+.1f} %")
        oc = r["open_choices"]
        lines.append(f"track_factor 1 instead of 2 changes the RMS by up to "
                     f"{oc.largest_change('track_factor', 'none'):.2f} % (healthy), "
                     f"{oc.largest_change('track_factor', '11'):.2f} % (damper 11 failed)")
        lines.append(f"J_w 350-1400 kg m² changes the RMS by up to "
                     f"{oc.largest_change('J_w', 'none'):.2g} % (healthy), "
                     f"{oc.largest_change('J_w', '11'):.3f} % (damper 11 failed)")
        return lines

    def write(self, folder: str | os.PathLike) -> list[str]:
        """Write every PNG, CSV and ``report.md`` into ``folder``; return the paths.

        Parameters
        ----------
        folder : str or os.PathLike
            Output folder; created if missing, existing files in it replaced.
        """
        folder = check_output_folder(folder)
        folder.mkdir(parents=True, exist_ok=True)
        written: list[str] = []
        sections = []
        for result in self.results.values():
            if hasattr(result, "plot"):
                out = result.plot(str(folder))
                written += out if isinstance(out, list) else [out]
            written += [t.write_csv(folder) for t in result.tables()]
            sections.append(result.markdown())
        written.append(self._write_report(folder, sections))
        return written

    def _write_report(self, folder: Path, sections: list[str]) -> str:
        from damperwatch.atomic import atomic_output

        s = self.settings
        header = [
            "# Reproduction of the paper's experiments",
            f"damperwatch {__version__}; {'quick' if s.quick else 'full'} run, "
            f"{s.n_seeds} seeds per condition and synthesis (seeds {s.seeds[0]}-{s.seeds[-1]}, "
            f"the same for every condition), syntheses {', '.join(s.syntheses)}, "
            f"{self.n_records} time-domain records at {s.fs:g} Hz, computed in "
            f"{self.elapsed:.0f} s with {s.n_jobs} job(s).  Track: σ = "
            f"{s.track.sigma * 1e3:.2f} mm (QN1), {s.track.length:g} m, "
            f"{s.track.component_count} components, {s.track.wavelength_min:g}-"
            f"{s.track.wavelength_max:g} m, L0 = {s.track.smoothing_length:g} m; bogie: "
            f"Table 1, track_factor = {s.params.track_factor:g}, J_w = {s.params.J_w:g} kg m².",
            "## Key numbers",
            "\n".join(f"- {line}" for line in self.key_numbers()),
            "## Tables",
            _COLUMNS,
        ]
        path = folder / "report.md"
        with atomic_output(path) as tmp:
            tmp.write_text("\n\n".join(header + sections) + "\n", encoding="utf-8")
        return str(path)


def _unique(conditions: list[Condition]) -> tuple[list[Condition], dict[str, str]]:
    """Conditions simulated once each, and the representative key of every key."""
    first: dict[tuple, Condition] = {}
    alias = {}
    for c in conditions:
        ident = (c.speed_kmh, c.damper, c.params, c.track)
        alias[c.key] = first.setdefault(ident, c).key
    return list(first.values()), alias


def reproduce(settings: ReproductionSettings | None = None, progress: bool = True
              ) -> Reproduction:
    """Compute every experiment.

    Parameters
    ----------
    settings : ReproductionSettings, optional
        Defaults to the full run.
    progress : bool
        Show a tqdm progress bar of the records on stderr (hidden if not a terminal).

    Returns
    -------
    Reproduction
        Call :meth:`Reproduction.write` to write the files.
    """
    from tqdm.auto import tqdm

    s = settings or ReproductionSettings()
    start = time.perf_counter()
    conds, alias = _unique([c for m in _WITH_RECORDS for c in m.conditions(s)])
    total = len(conds) * len(s.syntheses) * s.n_seeds
    with tqdm(total=total, unit="record", desc="records", disable=None if progress else True,
              leave=False) as bar:
        stats = run_conditions(conds, s.syntheses, s.seeds, s.n_jobs, s.fs, bar.update)
    full: dict[tuple[str, str], SeedStatistics] = {
        (key, syn): stats[(rep, syn)] for key, rep in alias.items() for syn in s.syntheses}
    results = {
        "figure6": figure6.compute(s, full),
        "figure7": speed_sweep.compute(s, full),
        "figure8": damping_ratio.compute(s, full),
        "figures9_10": single_damper.compute(s, full),
        "records": record_length.compute(s, full, key=figure6.KEY),
        "open_choices": open_choices.compute(s, full),
    }
    # records: the pool's, the record-length study's and Figure 6's plotted one
    n_records = total + len(s.syntheses) * s.n_seeds + 1
    return Reproduction(s, results, n_records, time.perf_counter() - start)
