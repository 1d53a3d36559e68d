"""The detectors and the sensor's own filters: a high-pass (AC-coupled, IEPE
accelerometers) and an anti-aliasing low-pass.

The same records scored as simulated and after a causal Butterworth filter on
every channel (what an analogue filter does): 2nd-order high-pass at 0.3 / 0.5 /
1 Hz, and a 4th-order low-pass at 0.4 fs (a logger's anti-aliasing filter).
Statistic of the Kalman bank against its margin, and the verdicts of the Kalman
and RMS detectors.

Records: the first healthy and faulty (<= 0.4 of c_b) records of the stress
table's ``beyond: hard`` row (item-1 hard conditions, 2 km at 500 Hz, seed 2400).

Usage::

    nice -n 10 python analysis/kalman_sensor_filters.py [--n-healthy 12] [--n-faulty 8]
        [-o analysis/output/kalman_sensor_filters.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import scipy.signal

from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.registry import make_detector

sys.path.insert(0, str(Path(__file__).parent))
import stress_table

FILTERS = {"high-pass 0.3 Hz": ("highpass", 0.3, 2), "high-pass 0.5 Hz": ("highpass", 0.5, 2),
           "high-pass 1 Hz": ("highpass", 1.0, 2), "low-pass 0.4 fs": ("lowpass", 0.4, 4)}


def filtered(rec, kind: str, corner: float, order: int):
    """``rec`` through a causal Butterworth filter (``corner`` in Hz, or x fs for low-pass)."""
    wn = corner * rec.fs if kind == "lowpass" else corner
    sos = scipy.signal.butter(order, wn, btype=kind, fs=rec.fs, output="sos")
    return dataclasses.replace(rec, accelerations=scipy.signal.sosfilt(sos, rec.accelerations,
                                                                       axis=1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=12)
    ap.add_argument("--n-faulty", type=int, default=8)
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("-o", "--output", default="analysis/output/kalman_sensor_filters.json")
    args = ap.parse_args(argv)
    specs = stress_table.row_specs("beyond: hard", 100, 3, 2400)
    healthy = stress_table.load_records(specs[:1], Path(args.cache), 1)[:args.n_healthy]
    faulty = stress_table.load_records(specs[1:], Path(args.cache), 1)
    faulty = [r for r in faulty if r.metadata["labels"]["level"] <= 0.4][:args.n_faulty]
    kal = KalmanDetector().fit(None)
    rms = make_detector("rms").fit(None)
    rows = []
    for rec in healthy + faulty:
        lab = rec.metadata["labels"]
        row = {"failed": lab["failed"], "level": lab["level"], "speed_kmh": lab["speed_kmh"],
               "statistic": {}, "kalman": {}, "rms": {}}
        for name, rec_f in [("as simulated", rec)] + [
                (n, filtered(rec, *f)) for n, f in FILTERS.items()]:
            row["statistic"][name] = float(kal.decision_statistic([rec_f])[0])
            row["kalman"][name] = kal.detect([rec_f])[0].damper
            row["rms"][name] = rms.detect([rec_f])[0].damper
        rows.append(row)
        print(lab["failed"], " ".join(f"{k}={v:.3f}" for k, v in row["statistic"].items()),
              flush=True)
    summary = {}
    for kind in ("healthy", "faulty"):
        sub = [r for r in rows if (r["failed"] == "none") == (kind == "healthy")]
        summary[kind] = {"n": len(sub), **{
            det: {name: int(sum(r[det][name] == r["failed"] for r in sub))
                  for name in sub[0]["statistic"]} for det in ("kalman", "rms")}}
    out = {"margin": kal.margin_, "rows": rows, "right_verdicts": summary}
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
