"""What each step of the b2pair round buys for the Kalman bank on B21,B22 alone.

Scores records with the bank on B21,B22 under the steps of
:mod:`damperwatch.detectors.point_settings`, one after the other:

``base``     main 65b9a2b: order-4 low-pass, +/-5 % delay search, no fault tracks;
``lp8``      the order-8 low-pass at 3 m;
``lp8_dr3``  and the delay searched within +/-3 %;
``final``    and the fault tracks (the default of B21,B22 since this round).

Records (never an evaluation seed):

``faulty2200``  the widened hard conditions, seed 2200, 8 per (damper, level) cell
                (2 per format): 32 per level;
``pooltop``     the 30 healthy calibration records (seeds 800, 801) with the largest
                statistic under ``base`` (a cheap look at each step's healthy tail);
``pool``        all 320 of them (the margins themselves come from
                ``point_margins.py``).

Each record's statistic at zero margin, best fault, track, the healthy fit's
nuisance and every hypothesis's log-likelihood are stored, so any margin can be
applied offline (``--report``).

Usage::

    nice python analysis/axle_pair_settings.py --step final --records faulty2200 \
        --levels 0.0,0.2 -o analysis/output/b2pair/final_faulty2200.json
    python analysis/axle_pair_settings.py --report --margins base=0.0431,final=0.0100
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_table import LEVELS, load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector

#: The steps, as KalmanDetector settings on top of points=("B21", "B22").
STEPS: dict[str, dict] = {
    "base": {"lowpass_order": 4, "delay_range": 0.05, "fault_tracks": False},
    "lp8": {"lowpass_order": 8, "delay_range": 0.05, "fault_tracks": False},
    "lp8_dr3": {"lowpass_order": 8, "delay_range": 0.03, "fault_tracks": False},
    "final": {"lowpass_order": 8, "delay_range": 0.03, "fault_tracks": True},
}
OUT = Path("analysis/output/b2pair")
FAULTS = ("11", "12", "21", "22")


def records(which: str, cache: Path, top: int = 30) -> tuple[list, list[int]]:
    """The records of ``which`` and their indices in their set."""
    if which == "faulty2200":
        recs = load_records(widened_specs(0, 8, 2200, levels=LEVELS), cache, 1)
        return recs, list(range(len(recs)))
    recs = (load_records(widened_specs(160, 0, 800), cache, 1)
            + load_records(widened_specs(160, 0, 801), cache, 1))
    ids = list(range(len(recs)))
    if which == "pooltop":  # the main 65b9a2b statistics stored with the pools
        stat = []
        for name in ("seed800_part1.json", "seed801.json"):
            path = OUT / "base_pool_statistics" / name
            stat += json.loads(path.read_text())["statistic"]
        ids = [int(i) for i in np.argsort(stat)[-top:]]
        recs = [recs[i] for i in ids]
    return recs, ids


def run(step: str, which: str, levels: str, out: Path, cache: Path) -> None:
    recs, ids = records(which, cache)
    if levels:
        keep = [k for k, r in enumerate(recs)
                if str(r.metadata["labels"]["level"]) in levels.split(",")]
        recs, ids = [recs[k] for k in keep], [ids[k] for k in keep]
    det = KalmanDetector(points=("B21", "B22"), margin=0.0, **STEPS[step]).fit(None)
    rows = []
    start = time.perf_counter()
    for i, rec in zip(ids, recs):
        prof = det._scan([rec])
        lead, se = det._lead_and_se(prof)
        cls = det._class_ll(prof.ll)
        lab = rec.metadata["labels"]
        rows.append({"id": i, "stat": float(lead[0] - det.gap_sigmas * se[0]),
                     "lead": float(lead[0]), "se": float(se[0]), "n": int(prof.n[0]),
                     "best": FAULTS[int(np.argmax(cls[0, 1:]))], "failed": lab["failed"],
                     "level": lab["level"], "fs": rec.fs, "ll": prof.ll[0].tolist(),
                     "track": prof.track[0].tolist(), "theta0": prof.theta[0, 0].tolist()})
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"step": step, "settings": STEPS[step], "records_set": which,
                               "seconds": time.perf_counter() - start, "records": rows}))


def cells(rows: list[dict], margin: float) -> list[tuple[int, int, int, int]]:
    """(right, missed, wrong damper, records) per level of ``LEVELS``."""
    out = []
    for level in LEVELS:
        rs = [r for r in rows if r["level"] == level]
        if not rs:
            out.append((0, 0, 0, 0))
            continue
        right = sum(r["stat"] > margin and r["best"] == r["failed"] for r in rs)
        missed = sum(r["stat"] <= margin for r in rs)
        out.append((right, missed, len(rs) - right - missed, len(rs)))
    return out


def report(margins: dict[str, float]) -> str:
    """Markdown: per step, right damper (missed, wrong) per level on seed 2200 at its
    margin, and the largest healthy statistic of ``pooltop``."""
    lines = ["| step | margin | right damper at 0 / 0.2 / 0.4 / 0.6 / 0.8 (missed, wrong; "
             "records) | largest of the 30 worst healthy |", "| --- | --- | --- | --- |"]
    for step, margin in margins.items():
        rows = []
        for path in sorted(OUT.glob(f"{step}_faulty2200*.json")):
            rows += json.loads(path.read_text())["records"]
        top = OUT / f"{step}_pooltop.json"
        worst = (max(r["stat"] for r in json.loads(top.read_text())["records"])
                 if top.exists() else float("nan"))
        parts = [f"{100 * a / n:.0f} % ({b}, {c}; {n})" if n else "-"
                 for a, b, c, n in cells(rows, margin)]
        lines.append(f"| {step} | {margin:.4f} | {' / '.join(parts)} | {worst:.4f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", choices=tuple(STEPS), default="final")
    ap.add_argument("--records", choices=("faulty2200", "pooltop", "pool"),
                    default="faulty2200")
    ap.add_argument("--levels", default="", help="e.g. 0.0,0.2 (default: every level)")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("-o", "--output")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--margins", default="", help="with --report: step=margin,...")
    args = ap.parse_args(argv)
    if args.report:
        margins = {k: float(v) for k, v in (x.split("=") for x in args.margins.split(","))}
        print(report(margins))
        return 0
    out = Path(args.output or OUT / f"{args.step}_{args.records}.json")
    run(args.step, args.records, args.levels, out, Path(args.cache))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
