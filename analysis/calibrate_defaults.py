"""Where the detectors' default decision margins come from.

The model-based detectors need no training data, but their models are never
exact, so each carries a default margin: the evidence a failed damper needs
beyond the model's likelihood ratio.  This script draws 200 healthy records
under the hard conditions (``damperwatch.datasets.conditions``, through
``hard_conditions.make_set``; ``--mismatch`` overrides the relative parameter
perturbation; seed 1: never the evaluation seeds), and prints the margin each
detector's ``fit(healthy_records)`` learns for
a 1 % false-alarm rate: the Kalman bank's per-sample log-likelihood gap, the
RMS detector's log-odds (``calibrate="margin"``: references left as the
model's).  Those values are the ``margin`` defaults.

Usage::

    python analysis/calibrate_defaults.py [--n 200] [--seed 1] [--mismatch 0.05]
        [-o analysis/output/calibrate_defaults.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from hard_conditions import make_set


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mismatch", type=float, default=0.05)
    ap.add_argument("--false-alarm-rate", type=float, default=0.01)
    ap.add_argument("-o", "--output", default="analysis/output/calibrate_defaults.json")
    args = ap.parse_args(argv)

    from damperwatch.detectors.kalman import KalmanDetector
    from damperwatch.detectors.rms import RMSDetector

    records = make_set(args.n, 0, args.seed, args.mismatch)
    out = {"n": args.n, "seed": args.seed, "mismatch": args.mismatch,
           "false_alarm_rate": args.false_alarm_rate}
    for name, det in (("kalman", KalmanDetector(margin=0.0)),
                      ("rms", RMSDetector(margin=0.0, calibrate="margin"))):
        t0 = time.perf_counter()
        det.set_params(false_alarm_rate=args.false_alarm_rate).fit(records)
        out[name] = {"margin": det.margin_, "seconds": time.perf_counter() - t0}
        print(f"{name}: margin {det.margin_:.6g} ({time.perf_counter() - t0:.0f} s)")
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
