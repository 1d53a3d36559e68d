"""Item 2 per point set: the installed default on the same fresh healthy records for every
one of the 31 point sets.

Each set is scored by ``KalmanDetector(points=...)`` at its defaults (the set's own margin
from ``point_margins``, its own settings from ``point_settings``, the healthy grid where
``GRID_SETS`` has it), as ``damperwatch score --points`` would, on ``N`` healthy records of
the widened item-1 conditions (``widened_specs``) on one seed.  The sets share the records
(the same bogies, tracks and speeds), so their counts are correlated: a bogie that alarms
one set is the likeliest to alarm another.  Nothing is set or chosen on these records.

Usage::

    nice -n 10 python analysis/point_sets_fa.py --seed 2810 --n-healthy 300 --jobs 2

writes ``analysis/output/point_sets_fa/healthyN_SEED.json`` (one entry per set, each
record's verdict and fault score) and prints the table; ``--report`` prints it again.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

from joblib import Parallel, delayed
from scipy.stats import binomtest
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corner_settings import records

from damperwatch.atomic import atomic_output
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import POINT_SET_MARGINS
from damperwatch.detectors.point_settings import GRID_SETS

OUT = Path("analysis/output/point_sets_fa")
POINTS = ("B", "B11", "B12", "B21", "B22")
#: Pairs first (the issue asks for all ten), then singles, triples, quads and all five.
SETS = [s for k in (2, 1, 3, 4, 5) for s in itertools.combinations(POINTS, k)]


def score_set(points: tuple[str, ...], which: str, cache: Path) -> dict:
    """Every record of ``which`` through the default detector on ``points``."""
    det = KalmanDetector(points=points).fit(None)
    start = time.perf_counter()
    rows = []
    with threadpool_limits(limits=1, user_api="blas"):
        for i, rec in records(which, cache, 0, 1):
            d = det.detect([rec])[0]
            rows.append({"id": i, "damper": d.damper, "fault_score": d.fault_score})
    return {"points": list(points), "margin": POINT_SET_MARGINS[points],
            "grid": points in GRID_SETS, "n": len(rows),
            "false_alarms": sum(r["damper"] != "none" for r in rows),
            "alarm_ids": [r["id"] for r in rows if r["damper"] != "none"],
            "seconds": time.perf_counter() - start, "records": rows}


def table(results: list[dict]) -> str:
    """Markdown: one row per set, false alarms with the exact 95 % upper bound."""
    lines = ["| points | margin | grid | false alarms | exact 95 % upper bound | alarmed records |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in results:
        k, n = r["false_alarms"], r["n"]
        hi = binomtest(k, n).proportion_ci(method="exact").high
        lines.append(f"| {','.join(r['points'])} | {r['margin']} | "
                     f"{'yes' if r['grid'] else 'no'} | {k}/{n} | {hi:.1%} | "
                     f"{', '.join(map(str, r['alarm_ids'])) or '-'} |")
    k = sum(r["false_alarms"] for r in results)
    n = sum(r["n"] for r in results)
    lines.append(f"| all {len(results)} sets | | | {k}/{n} | | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2810)
    ap.add_argument("--n-healthy", type=int, default=300)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    which = f"healthy{args.n_healthy}_{args.seed}"
    path = OUT / f"{which}.json"
    if args.report:
        print(table(json.loads(path.read_text())["sets"]))
        return 0
    cache = Path(args.cache)
    records(which, cache, 0, 1)  # generated once here, before the workers read the cache
    OUT.mkdir(parents=True, exist_ok=True)
    results = []
    # Sets come back in order; each finished one is written, so a stopped run keeps them.
    for res in Parallel(n_jobs=args.jobs, return_as="generator")(
            delayed(score_set)(s, which, cache) for s in SETS):
        results.append(res)
        with atomic_output(path) as tmp:
            tmp.write_text(json.dumps({"records_set": which, "sets": results}))
        print(f"{','.join(res['points'])}: {res['false_alarms']}/{res['n']} "
              f"({res['seconds']:.0f} s)", flush=True)
    print(table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
