"""Time-domain statistics over track realisations, next to the closed form.

For every condition (speed, damper state, bogie, track) and synthesis, records
are simulated for the run's seeds; each gives the RMS and the maximum at the
five points (lead-in excluded) and, from the same realisation, its closed-form
steady-state RMS.  The three numbers separate the two reasons a record's RMS
departs from the ensemble closed form:

* finite record length (record RMS vs its own realisation's closed form), and
* the realisation itself (realisation closed form vs ensemble closed form),
  which is zero for the paper's fixed-amplitude synthesis.

Records are independent, so they run in parallel with joblib; each task seeds
its own track, so the results do not depend on the number of workers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from damperwatch.simulators.dofs import POINTS
from damperwatch.simulators.parameters import BogieParameters, DamperState
from damperwatch.simulators.simulate import expected_rms, simulate, steady_state_rms
from damperwatch.simulators.track import TrackSettings, synthesise

__all__ = [
    "Condition",
    "SeedStatistics",
    "closed_form",
    "increase_columns",
    "rms_columns",
    "run_conditions",
]


@dataclass(frozen=True)
class Condition:
    """One operating point of the model.

    Parameters
    ----------
    key : str
        Unique name of the condition within a run (e.g. ``"fig9 I 0.4"``).
    speed_kmh : float
        Running speed [km/h].
    damper : DamperState
        Damper (and spring) fractions.
    params : BogieParameters
        The bogie.
    track : TrackSettings
        The track; its ``synthesis`` is replaced per synthesis.
    """

    key: str
    speed_kmh: float
    damper: DamperState = field(default_factory=DamperState)
    params: BogieParameters = field(default_factory=BogieParameters)
    track: TrackSettings = field(default_factory=TrackSettings)

    @property
    def cost(self) -> float:
        """Relative cost of one record (its number of samples) [s of running]."""
        return self.track.length / (self.speed_kmh / 3.6)


@dataclass(frozen=True)
class SeedStatistics:
    """Per-seed results of one condition and synthesis.

    Attributes
    ----------
    condition : Condition
    synthesis : str
    seeds : ndarray, shape (n_seeds,)
    rms : ndarray, shape (n_seeds, 5)
        Record RMS after the lead-in at ``POINTS`` [m/s^2].
    peak : ndarray, shape (n_seeds, 5)
        Record maximum absolute acceleration after the lead-in [m/s^2].
    realisation_rms : ndarray, shape (n_seeds, 5)
        Closed-form steady-state RMS of each record's own track realisation [m/s^2].
    analysed_length : float
        Track length [m] covered by the analysed part of the records.
    """

    condition: Condition
    synthesis: str
    seeds: np.ndarray
    rms: np.ndarray
    peak: np.ndarray
    realisation_rms: np.ndarray
    analysed_length: float


def closed_form(condition: Condition) -> np.ndarray:
    """Ensemble closed-form RMS of a condition at ``POINTS`` [m/s^2], shape (5,).

    Parameters
    ----------
    condition : Condition
        The operating point (speed, dampers, bogie, track).
    """
    rms = expected_rms(condition.speed_kmh, condition.damper, condition.params, condition.track)
    return np.array([rms[p] for p in POINTS])


def _records(condition: Condition, synthesis: str, seeds: tuple[int, ...],
             fs: float) -> SeedStatistics:
    track = replace(condition.track, synthesis=synthesis)
    rms, peak, real = [], [], []
    start = 0.0
    for seed in seeds:
        profile = synthesise(track, seed)
        record = simulate(condition.speed_kmh, condition.damper, condition.params, profile,
                          fs=fs)
        r, m = record.rms(), record.peak()
        s = steady_state_rms(profile, condition.speed_kmh, condition.damper, condition.params)
        rms.append([r[p] for p in POINTS])
        peak.append([m[p] for p in POINTS])
        real.append([s[p] for p in POINTS])
        start = record.analysis_start
    analysed = track.length - start * condition.speed_kmh / 3.6
    return SeedStatistics(condition, synthesis, np.array(seeds), np.array(rms), np.array(peak),
                          np.array(real), float(analysed))


def run_conditions(
    conditions: Sequence[Condition],
    syntheses: Sequence[str],
    seeds: Sequence[int],
    n_jobs: int = 1,
    fs: float = 500.0,
    progress: Callable[[int], None] | None = None,
) -> dict[tuple[str, str], SeedStatistics]:
    """Simulate every condition for every synthesis and seed.

    Parameters
    ----------
    conditions : sequence of Condition
        Keys must be unique.
    syntheses : sequence of str
        ``"paper"`` and/or ``"gaussian"``.
    seeds : sequence of int
        Track seeds, the same for every condition (common random numbers).
    n_jobs : int
        joblib worker processes (-1: all cores).  Does not change the results.
    fs : float
        Sampling rate [Hz].
    progress : callable, optional
        Called with the number of records finished after each task.

    Returns
    -------
    dict
        ``{(condition.key, synthesis): SeedStatistics}``.
    """
    from joblib import Parallel, delayed

    keys = [c.key for c in conditions]
    if len(set(keys)) != len(keys):
        raise ValueError(f"condition keys must be unique, got duplicates in {keys}")
    seeds = tuple(int(s) for s in seeds)
    # Longest records first, so that parallel workers finish together.
    tasks = sorted(((c, s) for c in conditions for s in syntheses), key=lambda t: -t[0].cost)
    jobs = (delayed(_records)(c, s, seeds, fs) for c, s in tasks)
    out: dict[tuple[str, str], SeedStatistics] = {}
    for stats in Parallel(n_jobs=n_jobs, return_as="generator")(jobs):
        out[(stats.condition.key, stats.synthesis)] = stats
        if progress is not None:
            progress(len(seeds))
    return out


def rms_columns(closed: float, stats: dict[str, SeedStatistics], point: int) -> dict[str, float]:
    """Table columns comparing the closed form with the records at one point.

    Parameters
    ----------
    closed : float
        Ensemble closed-form RMS [m/s^2].
    stats : dict of str to SeedStatistics
        Per synthesis.
    point : int
        Index into ``POINTS``.

    Returns
    -------
    dict
        ``rms_closed_form_m_s2``; per synthesis ``rms_<s>_records_mean_m_s2`` and
        ``..._std_m_s2`` (sample standard deviation over seeds); for the Gaussian
        synthesis also ``rms_gaussian_realisations_mean_m_s2`` / ``..._std_m_s2``,
        the closed form of each record's own realisation.
    """
    row = {"rms_closed_form_m_s2": float(closed)}
    for name, s in stats.items():
        row[f"rms_{name}_records_mean_m_s2"] = float(np.mean(s.rms[:, point]))
        row[f"rms_{name}_records_std_m_s2"] = float(np.std(s.rms[:, point], ddof=1))
        if name == "gaussian":
            row["rms_gaussian_realisations_mean_m_s2"] = float(
                np.mean(s.realisation_rms[:, point]))
            row["rms_gaussian_realisations_std_m_s2"] = float(
                np.std(s.realisation_rms[:, point], ddof=1))
    return row


def increase_columns(closed: float, closed_ref: float, stats: dict[str, SeedStatistics],
                     ref: dict[str, SeedStatistics], point: int) -> dict[str, float]:
    """Percent increase of the RMS over a reference condition, both ways.

    The record values are per seed (same seed, same track, for the condition
    and its reference), then averaged: ``100 (rms / rms_ref - 1)``.

    Parameters
    ----------
    closed, closed_ref : float
        Closed-form RMS [m/s^2] of the condition and of its reference at ``point``.
    stats, ref : dict of str to SeedStatistics
        Per-seed record results of the condition and of its reference, per synthesis.
    point : int
        Index of the point in ``POINTS``.

    Returns
    -------
    dict
        ``increase_closed_form_percent`` and, per synthesis,
        ``increase_<s>_records_mean_percent`` / ``..._std_percent``.
    """
    row = {"increase_closed_form_percent": 100.0 * (closed / closed_ref - 1.0)}
    for name, s in stats.items():
        ratio = 100.0 * (s.rms[:, point] / ref[name].rms[:, point] - 1.0)
        row[f"increase_{name}_records_mean_percent"] = float(np.mean(ratio))
        row[f"increase_{name}_records_std_percent"] = float(np.std(ratio, ddof=1))
    return row
