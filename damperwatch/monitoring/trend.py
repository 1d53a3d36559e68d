"""A vehicle's trend: the sequential test over its history, as ``damperwatch trend`` reports it.

The baseline of each damper's remaining-fraction estimate is learned from the
vehicle's first ``reference_runs`` runs (taken as healthy: a vehicle enters
monitoring with dampers in service condition); the test runs from the next
run on.  With fewer than 3 runs nothing can be calibrated and every damper is
"ok" with no evidence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.monitoring.evidence import DAMPERS
from damperwatch.monitoring.sequential import DamperTrend, SequentialTest
from damperwatch.monitoring.store import RunRow

__all__ = ["DEFAULT_REFERENCE_RUNS", "VehicleTrend", "vehicle_trend"]

#: Runs at the start of a vehicle's history that define its healthy baseline.
DEFAULT_REFERENCE_RUNS = 50
_MIN_REFERENCE = 3


@dataclass(frozen=True)
class VehicleTrend:
    """The sequential test over one vehicle's runs in time order.

    Attributes
    ----------
    vehicle_id : str
        The vehicle.
    runs : list of RunRow
        Its runs, in time order (run ``k`` is ``runs[k]``).
    reference_runs : int
        Runs that defined the baseline (not tested).
    dampers : list of DamperTrend
        One per damper, in ``DAMPERS`` order.
    threshold : float
        Alarm threshold ``h`` [nats] (nan when not calibrated).
    """

    vehicle_id: str
    runs: list
    reference_runs: int
    dampers: list
    threshold: float

    @property
    def calibrated(self) -> bool:
        """True if there were enough runs for a baseline."""
        return self.reference_runs >= _MIN_REFERENCE

    def alarms(self) -> list[dict]:
        """Every alarm, in run order: damper, run index, time and file of the run."""
        out = [{"damper": t.damper, "run": int(k), "time": self.runs[k].time,
                "file": self.runs[k].file_name}
               for t in self.dampers for k in t.alarms]
        return sorted(out, key=lambda a: (a["run"], a["damper"]))

    def to_json(self) -> dict:
        """The JSON object of ``damperwatch trend --json`` (``docs/monitoring.md``)."""
        return {
            "vehicle_id": self.vehicle_id,
            "runs": len(self.runs),
            "alarms": self.alarms(),
            "dampers": {t.damper: {"status": str(t.status[-1]),
                                   "remaining_fraction": float(t.remaining_mean[-1]),
                                   "runs_since_change": int(t.runs_since_change[-1])}
                        for t in self.dampers},
        }


def vehicle_trend(vehicle_id: str, runs: list[RunRow],
                  reference_runs: int = DEFAULT_REFERENCE_RUNS,
                  test: SequentialTest | None = None) -> VehicleTrend:
    """Run the sequential test over one vehicle's history.

    Parameters
    ----------
    vehicle_id : str
        The vehicle.
    runs : list of RunRow
        Its runs in time order (:func:`~damperwatch.monitoring.store.read_runs`).
    reference_runs : int
        Runs at the start that define the healthy baseline.
    test : SequentialTest, optional
        Unfitted test with the parameters to use (defaults otherwise).

    Returns
    -------
    VehicleTrend
    """
    from sklearn.base import clone

    test = clone(test) if test is not None else SequentialTest()
    r = np.array([[run.remaining[d] for d in DAMPERS] for run in runs], float).reshape(-1, 4)
    v = np.array([run.speed_kmh for run in runs], float)
    m = min(int(reference_runs), len(runs))
    if m >= _MIN_REFERENCE:
        test.fit(r[:m], speed_kmh=v[:m])
        trends = test.run(r, start=m, speed_kmh=v, verdicts=[run.verdict for run in runs])
        return VehicleTrend(vehicle_id, list(runs), m, trends, test.threshold_)
    n = len(runs)
    zeros = np.zeros(n)
    dampers = []
    for j, d in enumerate(DAMPERS):
        mean = np.cumsum(r[:, j]) / np.arange(1, n + 1) if n else zeros
        dampers.append(DamperTrend(d, zeros, zeros, np.array(["ok"] * n, dtype=object), [],
                                   r[:, j], mean, np.full(n, np.nan), np.zeros(n, int)))
    return VehicleTrend(vehicle_id, list(runs), m, dampers, float("nan"))
