"""Protocol 6's identification from B21,B22, step by step (bogie 2821's 30 calibration runs).

``identify_bogie`` from Table 1 with the B21,B22 bank, printing after each step the
identified c_b, k_b, m_b, J_btheta over the truth and the step's mean profiled change.
``model``: as ``calibrate`` runs it (``nuisance_estimates``: the model's cross-level and
noise intensities); ``family``: the record's own profiled track (the decision's).
``elliptic``: as ``model``, with the elliptic band limit (``lowpass="elliptic"``);
``corners``: as ``model``, from the four corners (B11, B12, B21, B22) instead; a
comma-separated point set (``B,B21,B22``): as ``model``, from those points.
Output: ``analysis/output/b2pair_calibrated/identify_{mode}[_bogie{k}].txt`` (this
script's stdout).

Usage::

    nice -n 10 python analysis/b2pair_identify.py model 0 3
    nice -n 10 python analysis/b2pair_identify.py family 0 4
    nice -n 10 python analysis/b2pair_identify.py elliptic 0 6
    nice -n 10 python analysis/b2pair_identify.py corners 0 6
    nice -n 10 python analysis/b2pair_identify.py B,B21,B22 0 6
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import b2pair_calibrated as bc

from damperwatch.detectors.base import check_records
from damperwatch.detectors.calibration import identify_bogie
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.simulators.parameters import BogieParameters


def main(argv: list[str]) -> int:
    mode, k, steps = argv[0], int(argv[1]), int(argv[2])
    bogie, calibration, _ = bc.bogie_records(k)
    if mode == "family":
        KalmanDetector.nuisance_estimates = lambda self, records: self._scan(
            check_records(records, self.points_), family=True).theta

    extra = {"lowpass": "elliptic"} if mode == "elliptic" else {}

    points = ("B11", "B12", "B21", "B22") if mode == "corners" else \
        tuple(mode.split(",")) if "," in mode else bc.POINTS

    def make(p):
        return KalmanDetector(points=points, params=p, **extra)

    t = time.perf_counter()
    _, history = identify_bogie(calibration, make, BogieParameters(), max_iterations=steps)
    names = ("c_b", "k_b", "m_b", "J_btheta")
    for h in history:
        print({n: round(h["params"][n] / getattr(bogie, n), 3) for n in names},
              {n: round(v, 3) for n, v in h["mean"].items() if n in names}, flush=True)
    print(mode, "seconds", time.perf_counter() - t)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
