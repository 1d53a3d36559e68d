"""The refined healthy grid at 0.8 of c_b on a fresh seed: right damper and severity.

The grid decides, for the four corners and all five points, every record whose default
statistic lies near the margin (``in_grid_gate``): at 0.8 of c_b almost half.  Its
severity, the parabola vertex of the grid pass's profiled log-likelihoods, had not been
measured on such records (the figures of ``docs/evaluation.md`` at 0.8 are from before the
grid, 0.033-0.054).  Here the installed default (``KalmanDetector(points).fit(None)``) on
24 records per damper at 0.8 of c_b of seed 2816 (never used before; the widened item-1
conditions, a quarter in each (fs, length) of ``WIDENED_FORMATS``), one ``evidence`` pass
per record: the verdict, the severity of the true damper and of the damper named.
Nothing is set from these records.  ``--seed S`` runs the same design on another fresh
seed (outputs in ``seedS/``; seeds 2817 and 2818 were added on 25 Dec, after 2816's
report, to narrow the interval; nothing changed in between), and ``--report`` gives each
seed and their sum.

Usage::

    nice -n 10 python analysis/grid_severity.py --points B11,B12,B21,B22 [--part 0/2] \
        [--seed 2817]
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
#: Every seed scored so far, in order.
SEEDS = (2816, 2817, 2818)
SETS = ("B11,B12,B21,B22", "B,B11,B12,B21,B22")


def out_dir(seed: int) -> Path:
    """Outputs of ``seed``: 2816's at the top of ``OUT``, later seeds' in ``seedS/``."""
    return OUT if seed == SEED else OUT / f"seed{seed}"


def records(cache: Path, seed: int = SEED) -> list:
    return load_records(widened_specs(0, PER_DAMPER, seed, levels=(LEVEL,)), cache, 1)


def run(points: str, cache: Path, part: int, parts: int, seed: int = SEED) -> None:
    det = KalmanDetector(points=tuple(points.split(","))).fit(None)
    out = out_dir(seed)
    path = out / f"{points}_{part}of{parts}.json"
    rows = json.loads(path.read_text())["records"] if path.exists() else []
    done = {r["id"] for r in rows}
    out.mkdir(parents=True, exist_ok=True)
    for i, rec in list(enumerate(records(cache, seed)))[part::parts]:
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
            tmp.write_text(json.dumps({"points": points, "seed": seed, "margin": det.margin_,
                                       "records": rows}))
        print(points, i, verdict.damper, true, round(rows[-1]["severity_true"], 3), flush=True)


def _rows(points: str, seed: int) -> list[dict]:
    return [r for p in sorted(out_dir(seed).glob(f"{points}_*of*.json"))
            for r in json.loads(p.read_text())["records"]]


def report() -> str:
    lines = ["| points | seed | right damper at 0.8 (exact 95 % interval) | severity MAE, true "
             "damper (all / right verdicts) | remaining fraction reported when right: median "
             "(5-95 %) |", "| --- | --- | --- | --- | --- |"]
    for points in SETS:
        found = [(str(seed), _rows(points, seed)) for seed in SEEDS]
        found = [(s, rows) for s, rows in found if rows]
        if len(found) > 1:
            found.append(("+".join(s for s, _ in found), [r for _, rows in found for r in rows]))
        for seed, rows in found:
            lines.append(_line(points, seed, rows))
    return "\n".join(lines)


def _line(points: str, seed: str, rows: list[dict]) -> str:
    right = [r for r in rows if r["verdict"] == r["failed"]]
    ci = binomtest(len(right), len(rows)).proportion_ci(method="exact")
    err = np.array([abs(r["severity_true"] - r["remaining"]) for r in rows])
    err_r = np.array([abs(r["severity_true"] - r["remaining"]) for r in right])
    sev = np.array([r["severity_verdict"] for r in right])
    return (f"| {points} | {seed} | {len(right)}/{len(rows)} ({ci.low:.1%}-{ci.high:.1%}) | "
            f"{err.mean():.3f} / {err_r.mean():.3f} | {np.median(sev):.2f} "
            f"({np.quantile(sev, 0.05):.2f}-{np.quantile(sev, 0.95):.2f}) |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default=SETS[0])
    ap.add_argument("--part", default="0/1")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--generate", action="store_true")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--seed", type=int, default=SEED)
    args = ap.parse_args(argv)
    if args.report:
        print(report())
    elif args.generate:
        print(len(records(Path(args.cache), args.seed)), "records")
    else:
        k, n = (int(x) for x in args.part.split("/"))
        run(args.points, Path(args.cache), k, n, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
