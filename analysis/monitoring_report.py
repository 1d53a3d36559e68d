"""Markdown tables of ``monitoring_targets.py`` outputs: false alarms and alarm delays.

Usage::

    python analysis/monitoring_report.py OUT.json [OUT.json ...] [-o REPORT.md]

One row per output and condition (calibrated baseline, self-referenced baseline):
the false alarms over the healthy runs, then per fault level the histories whose
right damper was alarmed within the level's target (``monitoring_targets.LEVELS``),
the median delay and the histories with an alarm on a wrong damper (calibrated: in
the healthy prefix too); and the single-run verdicts' detections of the same faulty
runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def rows(path: Path) -> list[str]:
    res = json.loads(path.read_text())
    levels = res.get("levels", [0.8, 0.9])
    run = res.get("run", {})
    fmt = f", {run['length']:g} m at {run['fs']:g} Hz" if "length" in run else ""
    changed = ", " + ", ".join(f"{k} {v}" for k, v in run["changes"].items()
                               if k != "perturbation_widths") if run.get("changes") else ""
    name = f"{','.join(res.get('points', ['B11', 'B12', 'B21', 'B22']))}, vehicle " \
           f"{res['vehicle_seed']} ({run.get('conditions', 'monitoring')}{fmt}{changed}, " \
           f"{res.get('design', 'mild')})"
    out = []
    for cond, key in (("calibrated", "calibrated"), ("self-referenced", "self_referenced")):
        fa = res["conditions"][cond]
        cells = [f"{fa['false_alarms']}/{fa['n_healthy_runs']}"]
        for lv in levels:
            s = res["summary"][f"{lv}/{key}"]
            cells.append(f"{s['within_target']}/{s['histories']} (median {s['median_delay']:g}, "
                         f"wrong {s.get('histories_with_wrong_alarms', '-')})")
        out.append(f"| {name} | {cond} | " + " | ".join(cells) + " |")
    single = [f"{res['summary'][f'{lv}/single_run_detection']['detected']}/"
              f"{res['summary'][f'{lv}/single_run_detection']['runs']}" for lv in levels]
    out.append(f"| {name} | single-run verdict | {res['single_run_false_alarms']}/"
               f"{res['conditions']['calibrated']['n_healthy_runs']} | " + " | ".join(single)
               + " |")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outputs", nargs="+", type=Path)
    ap.add_argument("-o", "--output", type=Path)
    args = ap.parse_args(argv)
    from monitoring_targets import LEVELS

    levels = json.loads(args.outputs[0].read_text()).get("levels", [0.8, 0.9])
    head = ["| run | decision | false alarms (healthy runs) | "
            + " | ".join(f"{lv:g}: right damper within {LEVELS[lv]} runs" for lv in levels)
            + " |", "| --- " * (3 + len(levels)) + "|"]
    lines = head + [r for p in args.outputs for r in rows(p)]
    text = "\n".join(lines) + "\n"
    if args.output:
        args.output.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
