"""The rms detector's noise model and margin on the widened hard conditions.

The rms detector's default ``margin`` was set on the first, narrower hard
conditions (bogie parameters within 5 %, 2 km at 500 Hz), and its noise model
assumes a bogie within ``mismatch`` = 5 % of the model's.  Beyond that, its
false alarms grow with the record's length (10/120 at 10 km, ``stress_table.py
--rows beyond``): the finite-record scatter shrinks as 1/length, the bogie's
misfit does not.  This script scores, for several (``mismatch``,
``model_error``) settings:

* the calibration pool: healthy records of the widened hard conditions
  (:func:`~damperwatch.datasets.conditions.widened_specs`, every parameter
  within 10 %, 100-1000 Hz, 500 m-5 km), seeds 800 (160 records) and 801
  (320), the records the Kalman bank's margins were set on; the margin is
  :func:`~damperwatch.detectors.point_margins.margin_rule` of their fault
  log-odds at a 1 % target;
* held out, with that margin: the ``widened`` row of ``stress_table.py`` (its
  seed 1001: 100 healthy records, 16 per level) and rows beyond the
  calibration (seed 1100: 120 healthy, 8 per level), and a fresh long-record
  check (``--fresh-seed``).

Each record is scored once per setting at margin 0; the decision at margin m
is ``log-odds - m >= 0`` (the default threshold 0.5), the damper the best
fault class.

Usage::

    nice -n 10 python analysis/rms_margin.py [-o analysis/output/rms_margin.json]
    python analysis/rms_margin.py --report analysis/output/rms_margin.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from stress_table import load_records, right_by_level, row_specs

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.point_margins import margin_rule
from damperwatch.detectors.rms import RMSDetector

LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
#: (mismatch, model_error) settings scored; the first is the detector's default.
SETTINGS = ((0.05, 0.02), (0.10, 0.02), (0.05, 0.04), (0.10, 0.04), (0.15, 0.02))
#: Held-out rows: (name, stress-table row, healthy, per cell, seed).
HELD_OUT = (
    ("widened (seed 1001)", "widened", 100, 4, 1000),
    # The rows as renamed when the hard conditions' track stopped repeating; the other
    # beyond rows were on the 300-line track when the closing note's figures were made.
    ("beyond: hard", "beyond: 300-line track", 120, 2, 1100),
    ("beyond: 10 km at 100 Hz", "beyond: 10 km at 100 Hz, 300-line track", 120, 2, 1100),
    ("beyond: cross-level 0-2 mm", "beyond: cross-level 0-2 mm", 120, 2, 1100),
    ("beyond: tolerances 10 %", "beyond: tolerances 10 %", 120, 2, 1100),
    ("beyond: mismatch 15 %", "beyond: mismatch 15 %", 120, 2, 1100),
    ("beyond: 300 m at 1000 Hz", "beyond: 300 m at 1000 Hz", 120, 2, 1100),
    ("beyond: track not repeating", "beyond: hard", 120, 2, 1100),
    ("beyond: 10 km at 100 Hz, track not repeating", "beyond: 10 km at 100 Hz", 120, 2, 1100),
)


def _scored(det: RMSDetector, records: list) -> dict:
    """Fault log-odds at margin 0, best fault and labels of each record."""
    scores = det.class_scores(records)
    p0 = np.clip(scores[:, 0], 1e-300, 1.0)
    return {"log_odds": np.log1p(-p0) - np.log(p0),
            "best": np.array(["11", "12", "21", "22"])[np.argmax(scores[:, 1:], axis=1)],
            "failed": np.array([r.metadata["labels"]["failed"] for r in records]),
            "level": np.array([float(r.metadata["labels"]["level"]) for r in records])}


def _cells(s: dict, margin: float) -> dict:
    healthy = s["failed"] == "none"
    alarm = s["log_odds"] - margin >= 0
    out = {"false_alarms": int(alarm[healthy].sum()), "n_healthy": int(healthy.sum())}
    for level in LEVELS:
        sel = ~healthy & np.isclose(s["level"], level)
        right = alarm[sel] & (s["best"][sel] == s["failed"][sel])
        out[f"right_{level}"] = [int(right.sum()), int(sel.sum())]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default="analysis/output/rms_margin.json")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--fresh-seed", type=int, default=1400,
                    help="seed of the fresh 10 km / 5 km check (never looked at before)")
    ap.add_argument("--report", metavar="JSON", help="print the markdown table and exit")
    ap.add_argument("--settings", choices=("all", "default"), default="all",
                    help="score every setting of SETTINGS, or the detector's default only")
    args = ap.parse_args(argv)
    if args.report:
        print(report(json.loads(Path(args.report).read_text())))
        return 0
    cache = Path(args.cache)
    t0 = time.perf_counter()
    calib = (load_records(widened_specs(160, 0, 800), cache, 1)
             + load_records(widened_specs(320, 0, 801), cache, 1))
    held = {name: load_records(row_specs(row, nh, npc, seed), cache, 1)
            for name, row, nh, npc, seed in HELD_OUT}
    held[f"fresh: 10 km at 100 Hz (seed {args.fresh_seed})"] = load_records(
        row_specs("beyond: 10 km at 100 Hz", 120, 2, args.fresh_seed), cache, 1)
    print(f"records loaded in {time.perf_counter() - t0:.0f} s", flush=True)
    out = {"calibration_records": len(calib), "settings": []}
    for mismatch, model_error in SETTINGS if args.settings == "all" else SETTINGS[:1]:
        det = RMSDetector(mismatch=mismatch, model_error=model_error, margin=0.0).fit(None)
        cal = _scored(det, calib)["log_odds"]
        margin = margin_rule(cal, 0.01)
        entry = {"mismatch": mismatch, "model_error": model_error, "margin": margin,
                 "calibration_log_odds": cal.tolist(), "rows": {}}
        for name, recs in held.items():
            entry["rows"][name] = _cells(_scored(det, recs), margin)
        out["settings"].append(entry)
        print(f"mismatch {mismatch}, model_error {model_error}: margin {margin:.3f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        print(report({"settings": [entry]}), flush=True)
    path = Path(args.output)
    tmp = path.with_suffix(".part")
    tmp.write_text(json.dumps(out))
    tmp.replace(path)
    return 0


def report(res: dict) -> str:
    """One markdown row per setting and held-out row."""
    lines = ["| mismatch | model_error | margin | row | false alarms | right % at "
             "0 / 0.2 / 0.4 / 0.6 / 0.8 (records per level) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for e in res["settings"]:
        for name, c in e["rows"].items():
            right = right_by_level([c[f"right_{lv}"] for lv in LEVELS])
            lines.append(f"| {e['mismatch']:.2f} | {e['model_error']:.2f} | {e['margin']:.3f} "
                         f"| {name} | {c['false_alarms']}/{c['n_healthy']} | {right} |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
