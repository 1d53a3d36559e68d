"""The four corners' decision statistic by running speed: why 0.8 of c_b is missed at
60-74 km/h (a probe; nothing set or tuned from it).

Healthy: the calibration pools of seeds 800 and 801 (``analysis/output/point_margins_2pass``,
320 records of the widened hard conditions, regenerated into the cache to read their
speeds; :func:`low_speed_margin.calibration_pool_with_speeds`).  Faulty: the 48 records
at 0.8 of c_b and 60-74 km/h of ``speed_band_detection.py`` (seed 2730), scored at zero
margin.  Prints the healthy statistic per speed band and the faulty ones against the
table's margin and a few smaller ones.

Usage: ``nice -n 10 python analysis/low_speed_statistic.py``
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from low_speed_margin import POINTS, calibration_pool_with_speeds
from speed_band_detection import band_records

from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import POINT_SET_MARGINS


def main() -> int:
    margin = POINT_SET_MARGINS[POINTS]
    stat, speed = calibration_pool_with_speeds()
    print("healthy calibration records", stat.size)
    for lo, hi in ((60, 74), (74, 100), (100, 161)):
        q = np.sort(stat[(speed >= lo) & (speed < hi)])
        print(f" healthy {lo}-{hi}: n={q.size} max {q[-1]:.4f} 2nd {q[-2]:.4f} "
              f"99% {np.quantile(q, .99):.4f} median {np.median(q):.4f}")
    records = band_records(60.0, 74.0, 2730, Path("/tmp/sb-cache"))
    det = KalmanDetector(points=POINTS, margin=0.0).fit(None)
    s = det._statistic(det._scan(records))
    print(f"faulty 0.8, 60-74 km/h: n {s.size}, above the margin {margin:.4f}: "
          f"{(s > margin).sum()}, in (0, margin]: {((s > 0) & (s <= margin)).sum()}, "
          f"<= 0: {(s <= 0).sum()}")
    print(" quantiles", np.quantile(s, [0.1, 0.25, 0.5, 0.75, 0.9]).round(4))
    for thr in (0.0, 0.005, 0.01, 0.015, 0.02):
        print(f"  at margin {thr}: detected {(s > thr).sum()}/{s.size}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
