"""Which delay the Kalman bank's second pass should run at: a probe of two records.

The second pass (``KalmanDetector(relinearise=True)``) runs the track profile again at
the re-centred bogie; that profile fits the plain healthy model (no nuisance), and on
seed 801 record 80 (all five points) it chose a delay of 0.983 of the model's where the
record's is 1.017, and a failed damper fitted there (statistic 0.247; one pass -0.30).
On seed 800 record 37 the same search moved the delay the right way (0.958 -> 0.983,
the record's 0.997) and fixed it.  This script compares, at the re-centred bogie, the
bank at the first pass's delay and at the full search's, with the *profiled* healthy
log-likelihood per sample of each and the best fault's lead over it: choosing the
second pass's delay by the profiled healthy fit is right on all four cases (not
adopted yet: it changes the statistic, so the margins would be set again).  It also
prints the delay of :func:`~damperwatch.detectors.speed.estimate_speed` (front-rear
cross-correlation): right for record 80 (1.017), 4.5 % off for record 37 (0.952).

Calibration records only.  Usage: ``python analysis/kalman_second_pass_delay.py``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors import kalman as K
from damperwatch.detectors.speed import estimate_speed

CACHE = Path("/tmp/damperwatch-stress-cache")
ALL5 = ("B", "B11", "B12", "B21", "B22")
CORNERS4 = ("B11", "B12", "B21", "B22")
CASES = [(801, 80, ALL5), (801, 80, CORNERS4), (800, 37, CORNERS4), (800, 37, ALL5)]


def main() -> int:
    for seed, i, pts in CASES:
        r = load_records(widened_specs(160, 0, seed), CACHE, 1)[i]
        lab = r.metadata["labels"]
        det = K.KalmanDetector(points=pts).fit()
        step = max(1, math.floor(r.fs / det.max_fs + 1e-9))
        y = r.select(det.points_).accelerations[:, ::step]
        fs = r.fs / step
        start = math.ceil(r.analysis_start * fs - 1e-9)
        v = det._speed(r.speed_kmh)
        tr = det._track_profile(y, start, v, fs, True)
        p1, _ = det._bank_profile(y, start, r.speed_kmh, fs, tr, None)
        c = np.round(np.round(p1.theta[0, K._COMMON] / K.RECENTRE_STEP) * K.RECENTRE_STEP,
                     12) + 0.0
        faults, n = det.hypothesis_corners_ != "", p1.n
        true = r.speed_kmh / lab["true_speed_kmh"] * lab["param_a_b"] / det._bogie().a_b
        xcorr = r.speed_kmh / estimate_speed(r, r.speed_kmh).speed_kmh
        print(f"seed {seed} record {i}, {len(pts)} points: record's delay {true:.4f}, "
              f"cross-correlation {xcorr:.4f}; first pass: delay {tr[0]:.4f}, healthy "
              f"{p1.ll[0] / n:.3f} per sample, lead {(p1.ll[faults].max() - p1.ll[0]) / n:+.4f}")
        for name, tr2 in (("first pass's delay",
                           det._track_profile(y, start, v, fs, True, c, delay=tr[0])),
                          ("full search", det._track_profile(y, start, v, fs, True, c))):
            p2, _ = det._bank_profile(y, start, r.speed_kmh, fs, tr2, c)
            print(f"    second pass, {name:19s} delay {tr2[0]:.4f}: healthy "
                  f"{p2.ll[0] / n:.3f}, lead {(p2.ll[faults].max() - p2.ll[0]) / n:+.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
