"""Check: the b2pair round changes nothing for three or more points.

Re-scores a few calibration records of seed 800 (two per (fs, length) of
``WIDENED_FORMATS``: indices 0, 1, 40, 41, 80, 81, 120, 121 of the pool) with the
default Kalman bank on the four corners and on all five points, and compares
each record's decision statistic with the one stored in
``analysis/output/point_margins_2pass`` (computed at main 65b9a2b, before the
per-point-set settings of :mod:`damperwatch.detectors.point_settings`).

Usage::

    nice python analysis/b2pair_corner_check.py [--cache DIR] \
        [-o analysis/output/b2pair/corner_check.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from point_margins import POOL_DIR
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector

#: Pool indices checked: two per format.
INDICES = (0, 1, 40, 41, 80, 81, 120, 121)
#: Point sets checked and the seed-800 file that stores each one's pool.
SETS = {"B11,B12,B21,B22": "seed800_part0.json", "B,B11,B12,B21,B22": "seed800_part1.json"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("-o", "--output", default="analysis/output/b2pair/corner_check.json")
    args = ap.parse_args(argv)
    records = load_records(widened_specs(160, 0, 800), Path(args.cache), 1)
    records = [records[i] for i in INDICES]
    out = {"indices": list(INDICES), "sets": {}}
    worst = 0.0
    for key, name in SETS.items():
        stored = np.array(json.loads((POOL_DIR / name).read_text())["sets"][key]["statistic"])
        det = KalmanDetector(points=tuple(key.split(",")), margin=0.0).fit(None)
        now = det.decision_statistic(records)
        diff = np.abs(now - stored[list(INDICES)])
        worst = max(worst, float(diff.max()))
        out["sets"][key] = {"stored": stored[list(INDICES)].tolist(), "now": now.tolist(),
                            "max_abs_difference": float(diff.max())}
        print(f"{key}: largest |now - stored| = {diff.max():.3g}", flush=True)
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    return 0 if worst < 1e-8 else 1


if __name__ == "__main__":
    raise SystemExit(main())
