"""What a reproduction run computes: speeds, seeds, parallelism, the model.

One frozen object holds every choice of a run, so that a run is fully
described by it (and printed at the top of ``report.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.parameters import BogieParameters
from damperwatch.simulators.track import SYNTHESES, TrackSettings

__all__ = [
    "DAMPING_LEVELS",
    "SINGLE_DAMPER_CASES",
    "ReproductionSettings",
]

#: Remaining damping, as a fraction of c_b, of the reduced damper(s) (Table 2).
DAMPING_LEVELS: tuple[float, ...] = (1.0, 0.8, 0.6, 0.4, 0.2, 0.0)

#: Cases of Table 2: which damper is reduced.
SINGLE_DAMPER_CASES: dict[str, str] = {"I": "11", "II": "12", "III": "21", "IV": "22"}


@dataclass(frozen=True)
class ReproductionSettings:
    """Every choice of a reproduction run.

    Parameters
    ----------
    quick : bool
        Smoke-test mode: fewer time-domain speeds (the closed form keeps its
        fine speed grid, which is cheap).
    n_seeds : int
        Track realisations (seeds) per condition and synthesis for the
        time-domain statistics; at least 2, so that a spread exists.
    first_seed : int
        Seeds are ``first_seed, first_seed + 1, ...``.  The same seeds serve
        every condition (common random numbers), so differences between
        conditions are not blurred by track-to-track variation.
    n_jobs : int
        Worker processes for the time-domain records (joblib; -1 = all cores).
        Results do not depend on it.
    speed_kmh : float
        Reference speed of Figures 6, 8, 9 and 10 [km/h] (paper: 140).
    speed_range_kmh : (float, float)
        Speed range of Figure 7 [km/h] (20-160).
    closed_form_step_kmh : float
        Speed step of the closed-form sweep of Figure 7 [km/h].
    time_domain_speeds_kmh : tuple of float
        Speeds at which Figure 7 is also computed from time-domain records
        [km/h]; default every 10 km/h (quick: 40, 100, 160).
    params : BogieParameters
        The bogie (Table 1 defaults).
    track : TrackSettings
        The track (QN1, 2 km, 300 components); its ``synthesis`` is replaced
        by each of ``syntheses`` in turn.
    syntheses : tuple of str
        Track syntheses compared in the time domain; must include ``"paper"``.
    fs : float
        Sampling rate of the records [Hz].
    """

    quick: bool = False
    n_seeds: int = 20
    first_seed: int = 0
    n_jobs: int = 1
    speed_kmh: float = 140.0
    speed_range_kmh: tuple[float, float] = (20.0, 160.0)
    closed_form_step_kmh: float = 1.0
    time_domain_speeds_kmh: tuple[float, ...] = field(default=())
    params: BogieParameters = field(default_factory=BogieParameters)
    track: TrackSettings = field(default_factory=TrackSettings)
    syntheses: tuple[str, ...] = ("paper", "gaussian")
    fs: float = 500.0

    def __post_init__(self) -> None:
        if not (isinstance(self.n_seeds, int) and self.n_seeds >= 2):
            raise ParameterError(
                f"the number of seeds must be an integer >= 2 (a spread needs two records), "
                f"got {self.n_seeds!r}"
            )
        if not (isinstance(self.first_seed, int) and self.first_seed >= 0):
            raise ParameterError(f"first seed must be a non-negative integer, "
                                 f"got {self.first_seed!r}")
        if not (isinstance(self.n_jobs, int) and self.n_jobs != 0 and self.n_jobs >= -1):
            raise ParameterError(f"--jobs must be a positive integer or -1 (all cores), "
                                 f"got {self.n_jobs!r}")
        lo, hi = self.speed_range_kmh
        if not (0 < lo < hi <= 500):
            raise ParameterError(f"speed range must satisfy 0 < low < high <= 500 km/h, "
                                 f"got {self.speed_range_kmh!r}")
        if not (math.isfinite(self.closed_form_step_kmh) and self.closed_form_step_kmh > 0):
            raise ParameterError(f"closed-form speed step must be > 0 km/h, "
                                 f"got {self.closed_form_step_kmh!r}")
        if not self.time_domain_speeds_kmh:
            default = (40.0, 100.0, 160.0) if self.quick else tuple(
                float(v) for v in np.arange(lo, hi + 1e-9, 10.0))
            object.__setattr__(self, "time_domain_speeds_kmh", default)
        unknown = sorted(set(self.syntheses) - set(SYNTHESES))
        if unknown or "paper" not in self.syntheses:
            raise ParameterError(
                f"syntheses must include 'paper' (the paper's experiments use it) and be among "
                f"{list(SYNTHESES)}, got {list(self.syntheses)}")

    @property
    def seeds(self) -> tuple[int, ...]:
        """The seeds of every condition's records."""
        return tuple(range(self.first_seed, self.first_seed + self.n_seeds))

    @property
    def closed_form_speeds_kmh(self) -> np.ndarray:
        """Speeds of the closed-form sweep [km/h], shape (n,)."""
        lo, hi = self.speed_range_kmh
        n = round((hi - lo) / self.closed_form_step_kmh)
        return np.linspace(lo, lo + n * self.closed_form_step_kmh, n + 1)

    def track_for(self, synthesis: str) -> TrackSettings:
        """The run's track with one synthesis.

        Parameters
        ----------
        synthesis : str
            Track synthesis: ``"paper"`` or ``"gaussian"``.
        """
        return replace(self.track, synthesis=synthesis)
