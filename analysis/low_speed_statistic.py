"""The four corners' decision statistic by running speed: why 0.8 of c_b is missed at
60-74 km/h (a probe; nothing set or tuned from it).

Healthy: the calibration pools of seeds 800 and 801 (``analysis/output/point_margins_2pass``,
320 records of the widened hard conditions, regenerated into the cache to read their
speeds).  Faulty: the 48 records at 0.8 of c_b and 60-74 km/h of
``speed_band_detection.py`` (seed 2730), scored at zero margin.  The table's margin for the
four corners is 0.0250.  Prints the healthy statistic per speed band and the faulty ones
against a few margins.

Usage: ``nice -n 10 python analysis/low_speed_statistic.py``
"""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.datasets.spec import Range
from damperwatch.detectors.evaluation import truth_table
from damperwatch.detectors.kalman import KalmanDetector

pts = ("B11", "B12", "B21", "B22")
m = 0.0250
# healthy calibration statistics with their speeds (seed 800 parts + 801)
stat, speed = [], []
for seed, files in ((800, ["seed800_part0.json", "seed800_part1.json"]),
                    (801, ["seed801.json"])):
    for f in files:
        d = json.loads(Path("analysis/output/point_margins_2pass", f).read_text())
        if "B11,B12,B21,B22" in d["sets"]:
            s = d["sets"]["B11,B12,B21,B22"]["statistic"]
            recs = load_records(widened_specs(160, 0, seed), Path("/tmp/pool-cache"), 2)
            t = truth_table(recs)
            stat += s
            speed += list(t["speed_kmh"])
stat, speed = np.array(stat), np.array(speed)
print("healthy calibration records", stat.size)
for lo, hi in ((60, 74), (74, 100), (100, 161)):
    sel = (speed >= lo) & (speed < hi)
    q = np.sort(stat[sel])
    print(f" healthy {lo}-{hi}: n={sel.sum()} max {q[-1]:.4f} 2nd {q[-2]:.4f} "
          f"99% {np.quantile(q, .99):.4f} median {np.median(q):.4f}")
# faulty low-speed records at 0.8 (seed 2730), statistic at zero margin
recs = load_records(widened_specs(0, 12, 2730, speeds=Range(60.0, 74.0), levels=(0.8,)),
                    Path("/tmp/sb-cache"), 2)
det = KalmanDetector(points=pts, margin=0.0).fit(None)
prof = det._scan(recs)
s = det._statistic(prof)
print("faulty 0.8, 60-74 km/h: n", s.size, "above margin", (s > m).sum(),
      "in (0, margin]", ((s > 0) & (s <= m)).sum(), "<=0", (s <= 0).sum())
print(" quantiles", np.quantile(s, [0.1, 0.25, 0.5, 0.75, 0.9]).round(4))
for thr in (0.0, 0.005, 0.01, 0.015, 0.02):
    print(f"  at margin {thr}: detected {(s > thr).sum()}/{s.size}")
