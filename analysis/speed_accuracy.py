"""How well :func:`damperwatch.detectors.speed.estimate_speed` finds the running speed.

Held-out records of the hard conditions (``hard_conditions_spec``: every
parameter off the model, both track readings, tolerances, cross-level from
none to 1 mm, noise, 60-160 km/h; seed >= 1000), healthy and with one damper at
each level, over the (fs, length) formats of ``WIDENED_FORMATS``.  For each
record: the speed from the data alone (20-250 km/h), and refined from a given
speed 5 % low and 5 % high.  Prints and writes the relative error against the
true (simulated) speed: median, 95th percentile and largest absolute error, and
the share within 1 %, 2 % and 3 %, per damper state, with the number of records.

Usage::

    nice -n 10 python analysis/speed_accuracy.py [--n-healthy 40] [--n-per-cell 1]
        [--seed 1500] [-o analysis/output/speed_accuracy.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from damperwatch.datasets.conditions import widened_specs
from damperwatch.datasets.generate import record_for
from damperwatch.detectors.speed import estimate_speed

LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)


def _one(spec, index):
    rec = record_for(spec, index)
    lab = rec.metadata["labels"]
    true = lab["true_speed_kmh"]
    row = {"failed": lab["failed"], "level": lab["level"], "true_kmh": true, "fs": spec.fs,
           "length": spec.length, "cross_level": lab["cross_level"]}
    for name, given in (("none", None), ("low5", 0.95 * true), ("high5", 1.05 * true)):
        est = estimate_speed(rec, given)
        row[name] = {"error": est.speed_kmh / true - 1, "from_data": est.from_data,
                     "uncertainty": est.uncertainty_kmh / true, "ratio": est.peak_ratio}
    return row


def _stats(errors: np.ndarray) -> dict:
    a = np.abs(errors)
    return {"n": int(a.size), "median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max()), **{f"within_{k}pc": float(np.mean(a <= k / 100))
                                      for k in (1, 2, 3)}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=40)
    ap.add_argument("--n-per-cell", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1500)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("-o", "--output", default="analysis/output/speed_accuracy.json")
    args = ap.parse_args(argv)
    from joblib import Parallel, delayed

    specs = widened_specs(args.n_healthy, args.n_per_cell, args.seed, levels=LEVELS)
    rows = Parallel(n_jobs=args.jobs)(delayed(_one)(s, i) for s in specs
                                      for i in range(s.n_records))
    groups = {"healthy": [r for r in rows if r["failed"] == "none"]}
    for lv in LEVELS:
        groups[f"one damper at {lv:.1f}"] = [r for r in rows if r["failed"] != "none"
                                             and abs(r["level"] - lv) < 1e-9]
    groups["rails alike (healthy)"] = [r for r in groups["healthy"] if r["cross_level"] == 0]
    summary = {}
    print("| records | n | no speed: median / p95 / max abs. error, within 2 % | "
          "given 5 % low | given 5 % high |")
    print("| --- | --- | --- | --- | --- |")
    for name, group in groups.items():
        if not group:
            continue
        summary[name] = {k: _stats(np.array([r[k]["error"] for r in group]))
                         for k in ("none", "low5", "high5")}
        cells = [f"{100 * s['median']:.2f} / {100 * s['p95']:.2f} / {100 * s['max']:.2f} %, "
                 f"{100 * s['within_2pc']:.0f} %" for s in summary[name].values()]
        print(f"| {name} | {len(group)} | " + " | ".join(cells) + " |")
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"seed": args.seed, "summary": summary, "records": rows},
                              indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
