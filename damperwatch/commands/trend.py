"""``damperwatch trend``: the sequential decision per damper over each vehicle's history."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys

__all__ = ["format_trend", "register", "run"]


def register(subparsers) -> None:
    """Add the ``trend`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    p = subparsers.add_parser(
        "trend", help="per-damper sequential test over a monitoring history",
        description="Read a monitoring history (damperwatch score --history) and, per vehicle "
                    "in time order, run a CUSUM per damper on the evidence of each run: "
                    "status ok / watch / alarm, remaining damping over time, alarms.  The "
                    "first --reference-runs runs of each vehicle are its healthy baseline.")
    p.add_argument("database", metavar="DB.sqlite")
    p.add_argument("--vehicle-id", metavar="ID", help="only this vehicle")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per vehicle and line: vehicle_id, runs, alarms, "
                        "dampers (see docs/monitoring.md)")
    p.add_argument("-o", "--output", metavar="DIR",
                   help="folder for one trend figure per vehicle (trend_ID.png)")
    p.add_argument("--overwrite", action="store_true", help="replace existing figures")
    p.add_argument("--reference-runs", type=int, default=None, metavar="N",
                   help="runs at the start of each vehicle's history taken as its healthy "
                        "baseline (default 50)")
    p.add_argument("--arl", type=float, default=1e5, metavar="RUNS",
                   help="target average run length to a false alarm per damper; the alarm "
                        "threshold is ln(2 RUNS) with the severe-loss test, ln(RUNS) without "
                        "(default 1e5)")
    p.add_argument("--design-loss", type=float, default=0.03, metavar="FRACTION",
                   help="mild loss of remaining damping the first test is tuned to, fraction "
                        "of c_b (default 0.03)")
    p.add_argument("--severe-loss", type=float, default=0.3, metavar="FRACTION",
                   help="loss the second test is tuned to (a damper at 0.4 of c_b or less: "
                        "alarmed in two runs), fraction of c_b; 0 for the mild test alone "
                        "(default 0.3)")
    p.add_argument("--baseline-bound", action="store_true",
                   help="take each damper's healthy baseline at its lower 90 %% confidence "
                        "bound (z s / sqrt(n) below the reference's mean): fewer false alarms "
                        "from a baseline set too high, mild losses found later "
                        "(docs/monitoring.md, protocol 8)")
    p.set_defaults(run=run)


def format_trend(trend) -> str:
    """Plain-text report of one vehicle's trend.

    Parameters
    ----------
    trend : VehicleTrend
        From :func:`damperwatch.monitoring.trend.vehicle_trend`.
    """
    runs = trend.runs
    lines = [f"vehicle {trend.vehicle_id}: {len(runs)} runs, {runs[0].time} to {runs[-1].time}"]
    if not trend.calibrated:
        lines.append(f"  only {len(runs)} run(s): at least 3 are needed for the healthy "
                     "baseline; no test yet")
    else:
        tested = len(runs) - trend.reference_runs
        lines.append(f"  baseline: runs 0-{trend.reference_runs - 1}; {tested} run(s) tested; "
                     f"alarm at {trend.threshold:.1f} nats")
    for t in trend.dampers:
        se = t.remaining_se[-1]
        rem = f"{t.remaining_mean[-1]:.3f}" + (f" +/- {se:.3f}" if math.isfinite(se) else "")
        lines.append(f"  damper {t.damper}: {t.status[-1]:5s} remaining {rem} of c_b, "
                     f"evidence {t.statistic[-1]:.1f} nats, runs since change "
                     f"{t.runs_since_change[-1]}")
    for a in trend.alarms():
        lines.append(f"  ALARM damper {a['damper']} at run {a['run']} ({a['time']}, "
                     f"{a['file']})")
    return "\n".join(lines)


def _figure_name(vehicle_id: str) -> str:
    return "trend_" + (re.sub(r"[^A-Za-z0-9._-]+", "_", vehicle_id).strip("._") or "vehicle") \
        + ".png"


def run(args: argparse.Namespace) -> int:
    """Print (and plot) every vehicle's trend.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    from pathlib import Path

    from damperwatch.atomic import atomic_output, check_writable
    from damperwatch.exceptions import ParameterError
    from damperwatch.monitoring.sequential import SequentialTest
    from damperwatch.monitoring.store import read_runs
    from damperwatch.monitoring.trend import DEFAULT_REFERENCE_RUNS, vehicle_trend

    reference = DEFAULT_REFERENCE_RUNS if args.reference_runs is None else args.reference_runs
    if reference < 3:
        raise ParameterError(f"--reference-runs must be >= 3, got {reference}")
    test = SequentialTest(arl=args.arl, design_loss=args.design_loss,
                          severe_loss=args.severe_loss or None,
                          baseline_bound=args.baseline_bound)
    test._validate()
    folder = None
    if args.output:
        folder = Path(args.output)
        if folder.exists() and not folder.is_dir():
            raise ParameterError(f"-o {args.output!r} is a file; give a folder")
    vehicles = read_runs(args.database, args.vehicle_id)
    trends = [vehicle_trend(v, runs, reference, test) for v, runs in vehicles.items()]
    names = {t.vehicle_id: _figure_name(t.vehicle_id) for t in trends}
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        for name in names.values():  # every clash reported before any figure is written
            check_writable(folder / name, overwrite=args.overwrite)
    for t in trends:
        kinds = {(r.detector, r.model_sha256) for r in t.runs}
        if len(kinds) > 1:
            print(f"damperwatch trend: note: vehicle {t.vehicle_id} was scored by "
                  f"{len(kinds)} detector/model combinations; its evidence mixes them",
                  file=sys.stderr)
        if args.json:
            print(json.dumps(t.to_json()))
        else:
            print(format_trend(t))
        if folder is not None:
            from damperwatch.monitoring.plots import plot_trend

            with atomic_output(folder / names[t.vehicle_id], overwrite=args.overwrite) as tmp:
                plot_trend(t, tmp)
            if not args.json:
                print(f"  figure: {folder / names[t.vehicle_id]}")
    return 0
