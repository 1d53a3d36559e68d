"""What the healthy family costs B21,B22 on slow records: the bank told the truth.

B21,B22's misses at 0-0.4 of c_b on seed 2700 (``pairs640_heldout.py``) lie at 61-73
km/h, where a failed damper's lead over the healthy family is no larger than a healthy
bogie's.  Is that the records (too little of the damper in 20-30 s at those speeds) or
the family (c_b, k_b, m_b, J_btheta within 10 % and every corner within 5 %, which item 1
requires and which can take up much of one failed damper seen from one axle)?  This
probe scores the records below 75 km/h of seed 2700 (used: a probe, nothing is set from
it) with an *oracle* bank: the record's own bogie parameters, its true speed, no
nuisance (``mismatch = tolerance = 0``; the track profile kept), and compares its
statistic (the best fault's lead per sample less three standard errors) with the
installed bank's stored one, healthy records against faulty.

``--corners`` runs a second oracle that profiles the corners' +/-5 % as the installed
bank does (``tolerance = 0.05``) but is told the rest: it separates what the corners'
tolerances cost from what the common terms' +/-10 % cost (``oracle2700_corners.json``).

Usage::

    nice -n 10 python analysis/b2pair_oracle.py [--max-speed 75] [--corners]
    python analysis/b2pair_oracle.py --report [--corners]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pairs640_heldout as p640

from damperwatch.detectors.evaluation import record_labels
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import POINT_SET_MARGINS
from damperwatch.simulators.parameters import BogieParameters

OUT = Path("analysis/output/b2pair_elliptic/oracle2700.json")
OUT_CORNERS = Path("analysis/output/b2pair_elliptic/oracle2700_corners.json")
POINTS = ("B21", "B22")
STAGES = ("faulty", "extra", "healthy0", "healthy1")


def true_params(rec) -> BogieParameters:
    labels = record_labels(rec)
    return BogieParameters.from_dict({k[6:]: float(v) for k, v in labels.items()
                                      if k.startswith("param_") and k != "param_track_factor"})


def run(max_speed: float, tolerance: float = 0.0) -> None:
    out = {"max_speed_kmh": max_speed, "tolerance": tolerance, "records": []}
    for stage in STAGES:
        stored = json.loads((p640.OUT / f"B21,B22_{stage}.json").read_text())["records"]
        records = p640.stage_records(stage, Path("/tmp/pairs640-cache"))
        for i, rec in enumerate(records):
            labels = record_labels(rec)
            true_speed = float(labels["true_speed_kmh"])
            if true_speed >= max_speed or (stored["failed"][i] != "none"
                                           and stored["remaining"][i] > 0.41):
                continue
            det = KalmanDetector(points=POINTS, params=true_params(rec), mismatch=0.0,
                                 tolerance=tolerance, margin=0.0).fit(None)
            exact = dataclasses.replace(rec, speed_kmh=true_speed)
            prof = det._scan([exact])
            lead, se = det._lead_and_se(prof)
            out["records"].append({
                "stage": stage, "index": i, "failed": stored["failed"][i],
                "remaining": stored["remaining"][i], "speed_kmh": true_speed,
                "n": int(prof.n[0]), "installed": stored["statistic"][i],
                "installed_best": stored["best"][i], "oracle_lead": float(lead[0]),
                "oracle_se": float(se[0]),
                "oracle": float(lead[0] - det.gap_sigmas * se[0]),
                "oracle_best": ["11", "12", "21", "22"][
                    int(np.argmax(det._class_ll(prof.ll)[0, 1:]))]})
            print(out["records"][-1], flush=True)
    path = OUT_CORNERS if tolerance else OUT
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))


def report(corners: bool = False) -> str:
    d = json.loads((OUT_CORNERS if corners else OUT).read_text())
    rows = d["records"]
    margin = POINT_SET_MARGINS[POINTS]
    healthy = [r for r in rows if r["failed"] == "none"]
    faulty = [r for r in rows if r["failed"] != "none"]
    h_inst = max(r["installed"] for r in healthy)
    h_orac = max(r["oracle"] for r in healthy)
    told = ("bogie and speed, the corners profiled" if corners else
            "bogie and speed, the corners taken at 1")
    lines = [f"# B21,B22 below {d['max_speed_kmh']:g} km/h on seed 2700: installed bank "
             f"against an oracle told the {told} (tolerance {d.get('tolerance', 0.0):g})", "",
             f"{len(healthy)} healthy and {len(faulty)} faulty records (0-0.4 of c_b). "
             f"Largest healthy statistic: installed {h_inst:+.4f} (margin {margin:.4f}), "
             f"oracle {h_orac:+.4f}.", "",
             "| level | records | installed: right at its margin | oracle: right above its "
             "largest healthy | oracle: right above the installed margin |",
             "| --- | --- | --- | --- | --- |"]
    for level in (0.0, 0.2, 0.4):
        sel = [r for r in faulty if abs(r["remaining"] - level) < 1e-9]
        inst = sum(r["installed"] > margin and r["installed_best"] == r["failed"] for r in sel)
        orac = sum(r["oracle"] > h_orac and r["oracle_best"] == r["failed"] for r in sel)
        orac_m = sum(r["oracle"] > margin and r["oracle_best"] == r["failed"] for r in sel)
        lines.append(f"| {level:g} | {len(sel)} | {inst} | {orac} | {orac_m} |")
    lines += ["", "| record | level | speed [km/h] | samples | installed (best) | "
              "oracle (best) |", "| --- | --- | --- | --- | --- | --- |"]
    for r in sorted(faulty, key=lambda r: r["installed"]):
        lines.append(f"| {r['failed']} | {r['remaining']:g} | {r['speed_kmh']:.1f} | {r['n']} | "
                     f"{r['installed']:+.4f} ({r['installed_best']}) | {r['oracle']:+.4f} "
                     f"({r['oracle_best']}) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-speed", type=float, default=75.0)
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--corners", action="store_true",
                    help="profile the corners' +/-5 %% (tolerance 0.05) as the installed bank")
    args = ap.parse_args(argv)
    if args.report:
        print(report(args.corners))
    else:
        run(args.max_speed, 0.05 if args.corners else 0.0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
