"""The calibration's margin rules compared on one set of scored test runs.

``calibrated_bogie.py`` scores the test runs with the calibrated detector at one
margin and keeps every record's class scores.  The margin moves the fault
evidence ``e = log(sum_f P_f / P_none)`` by ``margin / temperature`` and nothing
else (the best damper and the severity do not depend on it), so the verdicts at
any other margin follow exactly: failed iff ``e + (m_used - m) / T >= 0``.  Each
rule's margin is computed from the calibration runs only (never from the test).

Usage::

    python analysis/calibrated_bogie_rules.py analysis/output/calibrated_bogie.json \
        --margins prior=0.0034 halves=0.06074 tail=0.1603
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

TEMPERATURE = 0.005
LEVELS = ("0.0", "0.2", "0.4", "0.6", "0.8")


def verdicts(records: list[dict], used: float, margin: float) -> list[str]:
    out = []
    for r in records:
        s = r["scores"]
        faults = {k: v for k, v in s.items() if k != "none"}
        total = sum(faults.values())
        e = (math.log(max(total, 1e-300)) - math.log(max(s["none"], 1e-300))
             + (used - margin) / TEMPERATURE)
        out.append(max(faults, key=faults.get) if e >= 0 else "none")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("result")
    ap.add_argument("--margins", nargs="+", required=True, metavar="RULE=MARGIN")
    ap.add_argument("--detector", default="kalman calibrated")
    args = ap.parse_args(argv)
    data = json.loads(open(args.result).read())
    used = float(data["margin"])
    records = data["results"][args.detector]["records"]
    truth = np.array([r["label"] for r in records])
    level = np.array([r["level"] for r in records])
    print(f"{len(records)} test runs scored at margin {used:.4g}")
    print(f"{'rule':<8} {'margin':>8} {'false alarms':>13} " +
          " ".join(f"{'at ' + lv:>9}" for lv in LEVELS) + f" {'<= 0.6':>9}")
    for item in args.margins:
        rule, _, value = item.partition("=")
        got = np.array(verdicts(records, used, float(value)))
        healthy = truth == "none"
        cells = []
        for lv in LEVELS:
            sel = (~healthy) & np.isclose(level, float(lv))
            cells.append(f"{int(np.sum(got[sel] == truth[sel]))}/{int(sel.sum())}")
        low = (~healthy) & (level <= 0.6 + 1e-9)
        fa = f"{int(np.sum(got[healthy] != 'none'))}/{int(healthy.sum())}"
        print(f"{rule:<8} {float(value):>8.4g} {fa:>13} " + " ".join(f"{c:>9}" for c in cells)
              + f" {int(np.sum(got[low] == truth[low]))}/{int(low.sum()):>3}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
