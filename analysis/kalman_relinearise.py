"""What the Kalman bank's second linearisation pass buys: one pass against two.

The bank profiles each hypothesis over the bogie's nuisance with innovations
linear in it, sensitivities taken at the bank's bogie.  A healthy bogie several
per cent off in two whole-bogie terms at once (seed 800, record 37: m_b +9 %,
k_b -9 %) scored 0.118 with the four corners, against a 99 % point of 0.006 over
its 160 records, because that linearisation is poor so far off.  This script
scores the same records with ``relinearise`` off and on (the track profile and
the bank again at the bogie the first pass found) and stores every record's
decision statistic, for healthy records (the false-alarm tail) and faulty ones
(the price in detection: the statistic against the margin, and the right damper).

Calibration seeds only (800 by default; see ``point_margins.py``).

Usage::

    nice -n 10 python analysis/kalman_relinearise.py --seed 800 --n-healthy 160 \\
        --n-per-cell 4 --sets B11+B12+B21+B22 --mismatch 0.10 \\
        -o analysis/output/kalman_relinearise.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from point_margins import point_sets
from point_margins_heldout import _stats
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector


def score(records: list, points: tuple[str, ...], mismatch: float,
          relinearise: bool) -> dict:
    """Decision statistic and verdict of every record, and seconds per record."""
    det = KalmanDetector(points=points, mismatch=mismatch, relinearise=relinearise).fit()
    t = time.perf_counter()
    stat, best = _stats(det, records)
    seconds = (time.perf_counter() - t) / max(1, len(records))
    return {"statistic": stat.tolist(), "best_fault": best.tolist(), "margin": det.margin_,
            "seconds_per_record": seconds}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=800)
    ap.add_argument("--n-healthy", type=int, default=160)
    ap.add_argument("--n-per-cell", type=int, default=4)
    ap.add_argument("--sets", default="default")
    ap.add_argument("--mismatch", type=float, default=0.10)
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("-o", "--output", default="analysis/output/kalman_relinearise.json")
    args = ap.parse_args(argv)
    cache = Path(args.cache)
    healthy = load_records(widened_specs(args.n_healthy, 0, args.seed, n_components=None),
                           cache, 1)
    faulty = load_records(widened_specs(0, args.n_per_cell, args.seed, n_components=None),
                          cache, 1) if args.n_per_cell else []
    labels = [(r.metadata["labels"]["failed"], r.metadata["labels"]["level"]) for r in faulty]
    out = {"seed": args.seed, "mismatch": args.mismatch, "track_components": "auto",
           "faulty_labels": labels, "sets": {}}
    for points in point_sets(args.sets):
        key = ",".join(points)
        out["sets"][key] = {}
        for relin in (False, True):
            name = "two passes" if relin else "one pass"
            res = {"healthy": score(healthy, points, args.mismatch, relin)}
            if faulty:
                res["faulty"] = score(faulty, points, args.mismatch, relin)
            out["sets"][key][name] = res
            h = np.array(res["healthy"]["statistic"])
            line = (f"{key:20s} {name:10s} healthy n={h.size} q99 {np.quantile(h, 0.99):.4f} "
                    f"max {h.max():.4f} (record {int(np.argmax(h))}) "
                    f"{res['healthy']['seconds_per_record']:.2f} s/rec")
            if faulty:
                f = res["faulty"]
                right = [b == lab[0] and s > f["margin"]
                         for b, s, lab in zip(f["best_fault"], f["statistic"], labels)]
                by = {lv: f"{sum(r for r, lab in zip(right, labels) if lab[1] == lv)}/"
                          f"{sum(1 for lab in labels if lab[1] == lv)}"
                      for lv in sorted({lab[1] for lab in labels})}
                line += f"; right at the default margin {f['margin']:.4f}: {by}"
            print(line, flush=True)
        Path(args.output).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
