"""The refined healthy grid at 0.8 of c_b on a fresh seed: right damper and severity.

The grid decides, for the four corners and all five points, every record whose default
statistic lies near the margin (``in_grid_gate``): at 0.8 of c_b almost half.  Its
severity, the parabola vertex of the grid pass's profiled log-likelihoods, had not been
measured on such records (the figures of ``docs/evaluation.md`` at 0.8 are from before the
grid, 0.033-0.054).  Here the installed default (``KalmanDetector(points).fit(None)``) on
24 records per damper at 0.8 of c_b of seed 2816 (never used before; the widened item-1
conditions, a quarter in each (fs, length) of ``WIDENED_FORMATS``), one ``evidence`` pass
per record: the verdict, the severity of the true damper and of the damper named.
Nothing is set from these records.

Usage::

    nice -n 10 python analysis/grid_severity.py --points B11,B12,B21,B22 [--part 0/2]
    python analysis/grid_severity.py --report
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_table import load_records

from damperwatch.atomic import atomic_output
from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector

OUT = Path("analysis/output/grid_severity")
SEED, LEVEL, PER_DAMPER = 2816, 0.8, 24
SETS = ("B11,B12,B21,B22", "B,B11,B12,B21,B22")


def records(cache: Path) -> list:
    return load_records(widened_specs(0, PER_DAMPER, SEED, levels=(LEVEL,)), cache, 1)


def run(points: str, cache: Path, part: int, parts: int) -> None:
    det = KalmanDetector(points=tuple(points.split(","))).fit(None)
    path = OUT / f"{points}_{part}of{parts}.json"
    rows = json.loads(path.read_text())["records"] if path.exists() else []
    done = {r["id"] for r in rows}
    OUT.mkdir(parents=True, exist_ok=True)
    for i, rec in list(enumerate(records(cache)))[part::parts]:
        if i in done:
            continue
        t0 = time.process_time()
        ev = det.evidence([rec])
        verdict = det.verdicts(ev.classes, ev.severity)[0]  # the decision rule of detect
        true = rec.metadata["labels"]["failed"]
        rows.append({"id": i, "failed": true, "verdict": verdict.damper,
                     "statistic": float(det._statistic(ev.details)[0]),
                     "severity_true": float(ev.severity([true])[0]),
                     "severity_verdict": verdict.remaining_fraction,
                     "remaining": float(rec.metadata["labels"]["level"]),
                     "speed_kmh": float(rec.speed_kmh), "fs": float(rec.fs),
                     "cpu_s": time.process_time() - t0})
        with atomic_output(path) as tmp:
            tmp.write_text(json.dumps({"points": points, "seed": SEED, "margin": det.margin_,
                                       "records": rows}))
        print(points, i, verdict.damper, true, round(rows[-1]["severity_true"], 3), flush=True)


def report() -> str:
    lines = ["| points | right damper at 0.8 (exact 95 % interval) | severity MAE, true damper "
             "(all / right verdicts) | remaining fraction reported when right: median "
             "(5-95 %) |", "| --- | --- | --- | --- |"]
    for points in SETS:
        rows = [r for p in sorted(OUT.glob(f"{points}_*of*.json"))
                for r in json.loads(p.read_text())["records"]]
        if not rows:
            continue
        right = [r for r in rows if r["verdict"] == r["failed"]]
        ci = binomtest(len(right), len(rows)).proportion_ci(method="exact")
        err = np.array([abs(r["severity_true"] - r["remaining"]) for r in rows])
        err_r = np.array([abs(r["severity_true"] - r["remaining"]) for r in right])
        sev = np.array([r["severity_verdict"] for r in right])
        lines.append(f"| {points} | {len(right)}/{len(rows)} ({ci.low:.1%}-{ci.high:.1%}) | "
                     f"{err.mean():.3f} / {err_r.mean():.3f} | {np.median(sev):.2f} "
                     f"({np.quantile(sev, 0.05):.2f}-{np.quantile(sev, 0.95):.2f}) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default=SETS[0])
    ap.add_argument("--part", default="0/1")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--generate", action="store_true")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    if args.report:
        print(report())
    elif args.generate:
        print(len(records(Path(args.cache))), "records")
    else:
        k, n = (int(x) for x in args.part.split("/"))
        run(args.points, Path(args.cache), k, n)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
