"""Four point sets with held-out false alarms on seed 2740, on pools of 640 and held out
again on a fresh seed (issue 8, item 2).

On seed 2740 (``point_margins_heldout.py --seed 2739 --sets triples,quads,singles``,
``analysis/output/point_margins_heldout2740/``) four sets raised false alarms at their
tabled margins (pools of 160 healthy records of seed 800): B,B11,B22 3 of 100,
B,B11,B21, B,B12,B21 and B,B12,B21,B22 1 each.  Their pools were grown to 640 as every
pair's was (``point_margins.py --seed S --sets ...`` for S in 801, 810, 811, default
settings), kept in ``analysis/output/point_margins_640_triples/`` (not in the pools the
table is built from: see ``docs/evaluation.md``).  This script scores 200 healthy
records of the widened hard conditions of seed 2750 (never used before; 50 per (fs,
length) of ``WIDENED_FORMATS``) with each set at zero margin and reports the false
alarms at the tabled margin and at ``pool_margin`` of the 640.

Usage::

    nice -n 10 python analysis/triples_heldout.py
    python analysis/triples_heldout.py --report
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from point_margins import round_pool
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import POINT_SET_MARGINS, pool_margin

SETS = ("B,B11,B22", "B,B12,B21", "B,B11,B21", "B,B12,B21,B22")
POOLS = Path("analysis/output/point_margins_640_triples")
OUT = Path("analysis/output/triples_heldout2750.json")
SEED = 2750


def report(res: dict) -> str:
    rows = ["| points | margin, 160 records (tabled) | false alarms | margin, 640 records | "
            "false alarms | largest held-out healthy |", "|" + " --- |" * 6]
    for key in SETS:
        if key not in res["sets"]:
            continue
        h = np.array(res["sets"][key])
        old = POINT_SET_MARGINS[tuple(key.split(","))]
        new = pool_margin(round_pool(key, POOLS)[0], 0.01)
        rows.append(f"| {key} | {old:.4f} | {(h > old).sum()}/{h.size} | {new:.4f} | "
                    f"{(h > new).sum()}/{h.size} | {h.max():.4f} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default="/tmp/pool-cache")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    res = json.loads(OUT.read_text()) if OUT.exists() else {"seed": SEED, "sets": {}}
    if not args.report:
        records = load_records(widened_specs(200, 0, SEED), Path(args.cache), 1)
        for key in SETS:
            if key in res["sets"]:
                continue
            det = KalmanDetector(points=tuple(key.split(",")), margin=0.0).fit(None)
            res["sets"][key] = det._statistic(det._scan(records)).tolist()
            tmp = OUT.with_suffix(".part")
            tmp.write_text(json.dumps(res))
            tmp.replace(OUT)
            print(key, "done", flush=True)
    print(report(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
