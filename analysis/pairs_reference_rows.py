"""Item 2 on the reference rows: every pair's installed default on the healthy records of
seed 2795's nine reference stress rows.

The per-set false alarms of ``point_sets_fa.py`` are on widened records only; B11,B12,
scored on these rows after its first adoption, raised 10/540 there where it had held 0/300
widened (``analysis/output/b11b12/rows_report.md``).  This scores the other eight pairs the
same way (B11,B12 and B21,B22 are in ``analysis/output/b11b12``): ``KalmanDetector(points)``
at its defaults, the set's own margin and settings, on the 60 healthy records of each row
(mismatch 0 / 5 / 10 %, no cross-level, speed error 3 / 5 %, 100 Hz, 500 m, 5 km).
Nothing is set on these records.

Usage::

    nice python analysis/pairs_reference_rows.py --part 0/2
    python analysis/pairs_reference_rows.py --report
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

from scipy.stats import binomtest
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from b11b12_settings import REFERENCE_ROWS, records

from damperwatch.atomic import atomic_output
from damperwatch.detectors.kalman import KalmanDetector

OUT = Path("analysis/output/pairs_reference_rows")
PAIRS = [p for p in itertools.combinations(("B", "B11", "B12", "B21", "B22"), 2)
         if p not in (("B11", "B12"), ("B21", "B22"))]


def run(pairs: list[tuple[str, ...]], cache: Path) -> None:
    healthy = {name: [r for r in records(f"row:{name}@2795", cache)
                      if r.metadata["labels"]["failed"] == "none"] for name in REFERENCE_ROWS}
    OUT.mkdir(parents=True, exist_ok=True)
    for points in pairs:
        det = KalmanDetector(points=points).fit(None)
        out = {}
        with threadpool_limits(limits=1, user_api="blas"):
            for name, recs in healthy.items():
                out[name] = det.decision_statistic(recs).tolist()
        with atomic_output(OUT / f"{','.join(points)}.json") as tmp:
            tmp.write_text(json.dumps({"margin": det.margin_, "statistic": out}))
        print(",".join(points), sum(x > det.margin_ for v in out.values() for x in v), flush=True)


def report() -> str:
    lines = ["| points | margin | false alarms, 9 rows x 60 (exact 95 % upper bound) | per row |",
             "| --- | --- | --- | --- |"]
    files = [OUT / f"{','.join(p)}.json" for p in PAIRS]
    files += [Path("analysis/output/b11b12/rear_reference_2795.json")]
    for path in files:
        if not path.exists():
            continue
        d = json.loads(path.read_text())
        per = [sum(x > d["margin"] for x in d["statistic"][n]) for n in REFERENCE_ROWS]
        n = sum(len(d["statistic"][r]) for r in REFERENCE_ROWS)
        k = sum(per)
        name = "B21,B22" if path.name.startswith("rear") else path.stem
        lines.append(f"| {name} | {d['margin']:.4f} | {k}/{n} "
                     f"({binomtest(k, n).proportion_ci(method='exact').high:.1%}) | "
                     f"{' '.join(map(str, per))} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="0/1")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    if args.report:
        print(report())
        return 0
    k, n = (int(x) for x in args.part.split("/"))
    run(PAIRS[k::n], Path(args.cache))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
