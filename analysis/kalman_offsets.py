"""The Kalman bank and a sensor's static offset (bias, a DC-coupled channel).

The same records scored with each channel offset by a constant drawn uniformly
within +/-``offset`` m/s^2 (one draw per channel and record), with the offset
removal of ``REMOVE_OFFSET`` off (the detector before it) and on; and, on the
plain records, off against on (what the removal changes where there is no offset:
the margins were set without it).

Records: the first healthy and faulty records of the stress table's
``beyond: hard`` row (item-1 hard conditions, 2 km at 500 Hz, seed 2400, from the
stress cache) and the offsets' seed 2461.

Usage::

    nice -n 10 python analysis/kalman_offsets.py [--n-healthy 12] [--n-faulty 8]
        [-o analysis/output/kalman_offsets.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

import damperwatch.detectors.kalman as kalman

sys.path.insert(0, str(Path(__file__).parent))
import stress_table

OFFSETS = (0.05, 0.2, 0.5)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=12)
    ap.add_argument("--n-faulty", type=int, default=8)
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("-o", "--output", default="analysis/output/kalman_offsets.json")
    args = ap.parse_args(argv)
    specs = stress_table.row_specs("beyond: hard", 100, 3, 2400)
    healthy = stress_table.load_records(specs[:1], Path(args.cache), 1)[:args.n_healthy]
    faulty = stress_table.load_records(specs[1:], Path(args.cache), 1)
    faulty = [r for r in faulty if r.metadata["labels"]["level"] <= 0.4][:args.n_faulty]
    det = kalman.KalmanDetector().fit(None)
    rng = np.random.default_rng(2461)
    rows = []
    for rec in healthy + faulty:
        row = {"failed": rec.metadata["labels"]["failed"],
               "level": rec.metadata["labels"]["level"], "statistic": {}}
        shifted = {f"{o:g}": dataclasses.replace(
            rec, accelerations=rec.accelerations + rng.uniform(-o, o, (len(rec.channels), 1)))
            for o in OFFSETS}
        for removal in (False, True):
            kalman.REMOVE_OFFSET = removal
            key = "removed" if removal else "kept"
            row["statistic"][f"0 {key}"] = float(det.decision_statistic([rec])[0])
            for name, r in shifted.items():
                row["statistic"][f"{name} {key}"] = float(det.decision_statistic([r])[0])
        rows.append(row)
        print(row["failed"], " ".join(f"{k}={v:.4f}" for k, v in row["statistic"].items()),
              flush=True)
    kalman.REMOVE_OFFSET = True
    margin = det.margin_
    summary = {}
    for kind in ("healthy", "faulty"):
        sub = [r for r in rows if (r["failed"] == "none") == (kind == "healthy")]
        cell = {"n": len(sub), "called_failed": {}}
        for key in sub[0]["statistic"]:
            cell["called_failed"][key] = int(sum(r["statistic"][key] > margin for r in sub))
        cell["largest_change_by_removal_without_offset"] = float(max(
            abs(r["statistic"]["0 removed"] - r["statistic"]["0 kept"]) for r in sub))
        summary[kind] = cell
    out = {"margin": margin, "offsets_m_s2": OFFSETS, "rows": rows, "summary": summary}
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
