"""A margin of its own below 81 km/h for the four corners: a replayed probe (issue 8).

Below 81 km/h the model's track (nothing shorter than 3 m) does not excite the frame's
pitch (7.50 Hz) and, below 74 km/h, its roll (6.85 Hz); there the four corners' healthy
statistic lies just below 0, while the table's margin (0.0250) is set by records at higher
speeds (``low_speed_statistic.py``).  This probe asks what a margin set on low-speed
healthy records alone would give, without changing the detector:

* calibration (``--stage pool``): 320 healthy records of the widened hard conditions at
  60-81 km/h (true speed), seed 812 (a calibration seed: never an evaluation seed), plus
  the records of the existing pools (seeds 800, 801) given a speed below 81 km/h;
  margin ``pool_margin`` at 1 %;
* held out (``--stage heldout``): seed 2760, never used before: 200 healthy records and
  12 per damper at 0.8 of c_b, 60-81 km/h, a quarter in each (fs, length) of
  ``WIDENED_FORMATS``.

Every record's statistic at zero margin and best fault are stored
(``analysis/output/low_speed_margin.json``); ``--report`` replays both margins.

Usage::

    nice -n 10 python analysis/low_speed_margin.py --stage pool
    nice -n 10 python analysis/low_speed_margin.py --stage heldout
    python analysis/low_speed_margin.py --report
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.datasets.spec import Range
from damperwatch.detectors.evaluation import truth_table
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import POINT_SET_MARGINS, pool_margin

POINTS = ("B11", "B12", "B21", "B22")
LOW = Range(60.0, 81.0)
OUT = Path("analysis/output/low_speed_margin.json")
FAULTS = np.array(["11", "12", "21", "22"])


def _score(records: list) -> dict:
    det = KalmanDetector(points=POINTS, margin=0.0).fit(None)
    prof = det._scan(records)
    best = FAULTS[np.argmax(det._class_ll(prof.ll)[:, 1:], axis=1)]
    t = truth_table(records)
    return {"statistic": det._statistic(prof).tolist(), "best": best.tolist(),
            "failed": [str(x) for x in t["failed"]],
            "speed_kmh": [float(x) for x in t["speed_kmh"]]}


def calibration_pool_with_speeds() -> tuple[np.ndarray, np.ndarray]:
    """The four corners' stored healthy statistics of calibration seeds 800 and 801
    (``analysis/output/point_margins_2pass``) and the speed [km/h] each record was given
    (its records regenerated into ``/tmp/pool-cache`` to read it), shapes (320,)."""
    stat, speed = [], []
    for seed, files in ((800, ("seed800_part0.json", "seed800_part1.json")),
                        (801, ("seed801.json",))):
        speeds = truth_table(load_records(widened_specs(160, 0, seed), Path("/tmp/pool-cache"),
                                          2))["speed_kmh"]
        for f in files:
            d = json.loads(Path("analysis/output/point_margins_2pass", f).read_text())
            s = d["sets"].get(",".join(POINTS))
            if s:
                stat += s["statistic"]
                speed += list(speeds)
    return np.array(stat), np.array(speed, dtype=float)


def _existing_low_pool() -> list[float]:
    """Seeds 800 and 801's four-corner statistics of records given < 81 km/h."""
    stat, speed = calibration_pool_with_speeds()
    return stat[speed < LOW.high].tolist()


def report(res: dict) -> str:
    pool = np.array(res["pool"]["statistic"] + res["pool"]["existing"])
    low = pool_margin(pool, 0.01)
    table = POINT_SET_MARGINS[POINTS]
    h = res["heldout"]
    stat, best, failed = (np.array(h[k]) for k in ("statistic", "best", "failed"))
    healthy = failed == "none"
    rows = [f"calibration pool below 81 km/h: {pool.size} records, largest {pool.max():.4f}",
            "| margin | held-out false alarms (95 % upper bound) | right damper at 0.8 of c_b |",
            "| --- | --- | --- |"]
    for name, m in ((f"table {table:.4f}", table), (f"low-speed pool {low:.4f}", low)):
        k, n = int((stat[healthy] > m).sum()), int(healthy.sum())
        ub = binomtest(k, n).proportion_ci(0.95).high  # exact (Clopper-Pearson)
        r = int(((stat > m) & (best == failed))[~healthy].sum())
        rows.append(f"| {name} | {k}/{n} ({100 * ub:.1f} %) | {r}/{int((~healthy).sum())} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stage", choices=("pool", "heldout"))
    ap.add_argument("--cache", default="/tmp/ls-cache")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    res = json.loads(OUT.read_text()) if OUT.exists() else {}
    if args.stage == "pool":
        recs = load_records(widened_specs(320, 0, 812, speeds=LOW), Path(args.cache), 1)
        res["pool"] = {**_score(recs), "seed": 812, "existing": _existing_low_pool()}
    elif args.stage == "heldout":
        recs = load_records(widened_specs(200, 12, 2760, speeds=LOW, levels=(0.8,)),
                            Path(args.cache), 1)
        res["heldout"] = {**_score(recs), "seed": 2760}
    if args.stage:
        # Another stage may have written meanwhile: keep its part.
        now = json.loads(OUT.read_text()) if OUT.exists() else {}
        now[args.stage] = res[args.stage]
        tmp = OUT.with_suffix(f".{args.stage}.part")
        tmp.write_text(json.dumps(now))
        tmp.replace(OUT)
    if args.report or ("pool" in res and "heldout" in res):
        print(report(json.loads(OUT.read_text())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
