"""The Kalman bank on records that start with the bogie already running (no lead-in).

A logger's CSV has no lead-in: the first sample is mid-run.  The filters start
from a zero state, and their start-up transient enters the likelihood unless it
is left out.  For each record the same samples are scored (1) as the file gives
them, with the filters' run-in left out for ``skip`` seconds (0 is the detector
before ``FILTER_RUN_IN_S``), and (2) with the simulation's own lead-in before
them (the filters then settle on data the statistic does not use).

Conditions: the model's bogie (Table 1), 1200 m Gaussian track, cross-level
0.3 mm, 120 km/h, 500 Hz, all four corners; healthy, damper 11 gone, damper 21 at
0.4 of c_b; simulation seeds 2450-2455 (fresh).

Usage::

    nice -n 10 python analysis/kalman_run_in.py [-o analysis/output/kalman_run_in.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

import damperwatch.detectors.kalman as kalman
from damperwatch.records import Record
from damperwatch.simulators import DamperState, TrackSettings, simulate

SKIPS = (0.0, 0.5, 1.0, 2.0, 3.0)
STATES = {"none": {}, "11 at 0": {"11": 0.0}, "21 at 0.4": {"21": 0.4}}
SEEDS = tuple(range(2450, 2456))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="analysis/output/kalman_run_in.json")
    args = ap.parse_args(argv)
    track = TrackSettings(length=1200.0, synthesis="gaussian", cross_level_sigma=0.3e-3)
    default_run_in = kalman.FILTER_RUN_IN_S
    kalman.FILTER_RUN_IN_S = 0.0  # the skip alone decides what is left out
    det = kalman.KalmanDetector().fit(None)
    margin = det._default_margin()
    rows = []
    for seed in SEEDS:
        for state, dampers in STATES.items():
            rec = simulate(120.0, DamperState(dampers), track=track, seed=seed)
            start = int(np.ceil(rec.analysis_start * rec.fs))
            cut = Record(rec.accelerations[:, start:], rec.fs, rec.channels, rec.speed_kmh)
            stats = {f"{s:g}": float(det.decision_statistic(
                [dataclasses.replace(cut, analysis_start=s)])[0]) for s in SKIPS}
            lead = float(det.decision_statistic([rec])[0])
            rows.append({"seed": seed, "state": state, "statistic_by_skip_s": stats,
                         "statistic_with_lead_in": lead})
            print(seed, state, " ".join(f"{v:7.3f}" for v in stats.values()),
                  f"lead-in {lead:7.3f}", flush=True)
    summary = {}
    for state in STATES:
        sub = [r for r in rows if r["state"] == state]
        faulty = state != "none"
        summary[state] = {f"{s:g}": int(sum((r["statistic_by_skip_s"][f"{s:g}"] > margin)
                                            == faulty for r in sub)) for s in SKIPS}
        summary[state]["with lead-in"] = int(sum((r["statistic_with_lead_in"] > margin)
                                                 == faulty for r in sub))
        summary[state]["n"] = len(sub)
    out = {"margin": margin, "skips_s": SKIPS, "default_run_in_s": default_run_in,
           "rows": rows, "right_decision_by_skip": summary}
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
