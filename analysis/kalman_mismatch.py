"""The four-corner Kalman bank with its healthy family as wide as the bogies it must hold.

The bank profiles a common (whole-bogie) change of damping, stiffness, m_b and
J_btheta within +/-``mismatch`` (5 % by default) and each corner's within
+/-``tolerance``.  The hard conditions it must hold over have every parameter
within 10 %: a healthy bogie with c_b 9 % low lies outside the profiled box, and a
fault hypothesis explains it better.  The four false alarms on 300 healthy records
of the widened conditions with a track that does not repeat (seed 1601, statistics
0.058-0.199 against a margin of 0.0344) all had c_b 7-9 % low.

This script sets the margin for ``mismatch`` = 0.10 the way ``POINT_SET_MARGINS``
are set (:func:`~damperwatch.detectors.point_margins.pool_margin`, and the earlier
:func:`~damperwatch.detectors.point_margins.margin_rule`, on the 480
healthy calibration records of seeds 800 and 801) and compares both settings on
held-out records: the ``widened`` row (seed 1001: 100 healthy, 16 per level), the
widened set on a track that does not repeat (seed 1601: 300 healthy, 4 per level,
where the problem was seen), and a fresh seed never looked at (1701: 200 healthy,
16 per level).  Statistics of the default setting are reused where they are stored
(``point_margins_heldout/B11,B12,B21,B22.json``).

Usage::

    nice -n 10 python analysis/kalman_mismatch.py [-o analysis/output/kalman_mismatch.json]
    python analysis/kalman_mismatch.py --report analysis/output/kalman_mismatch.json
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
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import margin_rule, pool_margin

POINTS = ("B11", "B12", "B21", "B22")
FAULTS = np.array(["11", "12", "21", "22"])
LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
#: Held-out sets: name -> (stress-table row, healthy, per cell, stress-table seed).
HELD_OUT = {
    # Stress-table rows renamed when the hard conditions' track stopped repeating: the
    # sets measured on the 300-line track are now "widened, 300-line track".
    "widened (seed 1001)": ("widened, 300-line track", 100, 4, 1000),
    "widened, track not repeating (seed 1601)": ("widened", 300, 1, 1600),
    "widened, track not repeating (seed 1701, fresh)": ("widened", 200, 4, 1700),
    # Scored at 5 % by stress_table.py first (3/400 and 2/400 at the pool margin 0.0393).
    "widened (seed 1801, fresh)": ("widened, 300-line track", 400, 4, 1800),
    "widened, track not repeating (seed 1901, fresh)": ("widened", 400, 4, 1900),
}


def _stats(det: KalmanDetector, records: list) -> dict:
    prof = det._scan(records)
    cls = det._class_ll(prof.ll)
    return {"stat": det._statistic(prof).tolist(),
            "best": FAULTS[np.argmax(cls[:, 1:], axis=1)].tolist(),
            "failed": [r.metadata["labels"]["failed"] for r in records],
            "level": [float(r.metadata["labels"]["level"]) for r in records]}


def _cells(s: dict, margin: float) -> dict:
    stat, best = np.array(s["stat"]), np.array(s["best"])
    failed, level = np.array(s["failed"]), np.array(s["level"])
    healthy = failed == "none"
    alarm = stat > margin
    out = {"false_alarms": [int(alarm[healthy].sum()), int(healthy.sum())]}
    for lv in LEVELS:
        sel = ~healthy & np.isclose(level, lv)
        out[f"right_{lv}"] = [int((alarm[sel] & (best[sel] == failed[sel])).sum()),
                              int(sel.sum())]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", default="analysis/output/kalman_mismatch.json")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--mismatch", type=float, nargs="+", default=[0.05, 0.10])
    ap.add_argument("--report", metavar="JSON")
    ap.add_argument("--held-out", nargs="+", choices=list(HELD_OUT), default=list(HELD_OUT),
                    help="held-out sets to score (default all)")
    args = ap.parse_args(argv)
    if args.report:
        print(report(json.loads(Path(args.report).read_text())))
        return 0
    cache, path = Path(args.cache), Path(args.output)
    out = json.loads(path.read_text()) if path.exists() else {"settings": {}}
    t0 = time.perf_counter()
    for mismatch in args.mismatch:
        key = f"{mismatch:.2f}"
        entry = out["settings"].setdefault(key, {"mismatch": mismatch, "held_out": {}})
        det = KalmanDetector(points=POINTS, mismatch=mismatch, margin=0.0).fit(None)
        if "calibration" not in entry:
            calib = (load_records(widened_specs(160, 0, 800), cache, 1)
                     + load_records(widened_specs(320, 0, 801), cache, 1))
            entry["calibration"] = _stats(det, calib)["stat"]
            _save(out, path)
        # POINT_SET_MARGINS' rule (pool_margin); margin_rule was the rule before it.
        entry["margin"] = pool_margin(np.array(entry["calibration"]), 0.01)
        entry["margin_rule"] = margin_rule(np.array(entry["calibration"]), 0.01)
        _save(out, path)
        print(f"mismatch {key}: margin {entry['margin']:.4f} on {len(entry['calibration'])} "
              f"records ({time.perf_counter() - t0:.0f} s)", flush=True)
        for name, (row, nh, npc, seed) in HELD_OUT.items():
            if name in entry["held_out"] or name not in args.held_out:
                continue
            records = load_records(row_specs(row, nh, npc, seed), cache, 1)
            entry["held_out"][name] = _stats(det, records)
            _save(out, path)
            print(f"  {name}: {_cells(entry['held_out'][name], entry['margin'])} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    print(report(out))
    return 0


def _save(out: dict, path: Path) -> None:
    tmp = path.with_suffix(".part")
    tmp.write_text(json.dumps(out))
    tmp.replace(path)


def report(res: dict) -> str:
    """Markdown: one row per setting and held-out set."""
    lines = ["| mismatch | margin (calibration records) | held out | false alarms | right damper "
             "% at 0 / 0.2 / 0.4 / 0.6 / 0.8 (records per level) |",
             "| --- | --- | --- | --- | --- |"]
    for key, e in res["settings"].items():
        if "margin" not in e:
            continue
        for name, s in e["held_out"].items():
            c = _cells(s, e["margin"])
            right = right_by_level([c[f"right_{lv}"] for lv in LEVELS])
            lines.append(f"| {key} | {e['margin']:.4f} ({len(e['calibration'])}) | {name} | "
                         f"{c['false_alarms'][0]}/{c['false_alarms'][1]} | {right} |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
