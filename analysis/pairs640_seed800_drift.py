"""How far the code of today moves the seed-800 pool statistics of the pairs (a probe).

The pairs' seed-800 pools (``analysis/output/point_margins_2pass/seed800_part*.json``)
were scored at 943743b; seeds 801, 810 and 811 of the round pairs640 at 79a25be, after
``REMOVE_OFFSET``, ``FILTER_RUN_IN_S`` and the Riccati change.  The margins take the
stored values of both as they are (the rule was fixed before); this probe rescores, for
each of the nine pairs with the default settings, the seed-800 records whose stored
statistic is among the ``--top`` largest (the ones that set the tail), and stores both
values (``analysis/output/pairs640_seed800_drift.json``).

Usage::

    nice -n 10 python analysis/pairs640_seed800_drift.py --cache /tmp/b2pair-cache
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

PAIRS = ("B,B11", "B,B12", "B,B22", "B11,B22", "B,B21", "B11,B12", "B11,B21", "B12,B21",
         "B12,B22")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=5)
    ap.add_argument("--cache", default="/tmp/b2pair-cache")
    ap.add_argument("-o", "--output", default="analysis/output/pairs640_seed800_drift.json")
    args = ap.parse_args(argv)
    records = load_records(widened_specs(160, 0, 800, n_components=None), Path(args.cache), 1)
    stored: dict = {}
    for path in sorted(POOL_DIR.glob("seed800_part*.json")):
        stored.update(json.loads(path.read_text())["sets"])
    out = {"top": args.top, "pairs": {}}
    for key in PAIRS:
        old = np.array(stored[key]["statistic"])
        idx = np.argsort(old)[::-1][: args.top]
        det = KalmanDetector(points=tuple(key.split(",")), margin=0.0).fit(None)
        new = det.decision_statistic([records[i] for i in idx])
        out["pairs"][key] = {"records": idx.tolist(), "stored": old[idx].tolist(),
                             "now": np.asarray(new).tolist()}
        print(f"{key:8s} stored {np.round(old[idx], 4)} now {np.round(new, 4)}", flush=True)
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
