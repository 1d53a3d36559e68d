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

``--tell speed`` and ``--tell bogie`` split that second oracle's knowledge: the installed
bank (every setting of the point set, its nuisance box included) told only the true
speed; or told only the bogie (its parameters, ``mismatch = 0``, the corners profiled
as installed) and given the logged speed, as a user's file gives it
(``oracle2700_speed.json``, ``oracle2700_bogie.json``).

``--seed 2819 --max-speed 1000`` (and ``--seed 2700 --max-speed 1000``) scores every
record of that seed at 0-0.4 of c_b and every healthy one, at all speeds, with the
second oracle (the fresh seed 2819 was scored by the installed bank in protocol 5,
``analysis/output/b2pair_fine``); ``--part K/N`` takes every N-th record from the K-th
(``oracle{seed}_all_part{K}of{N}.json``), ``--report --seed S --max-speed 1000``
merges the parts of one seed or, with ``--seed 0``, of both.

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
OUT_TOLD = {"speed": Path("analysis/output/b2pair_elliptic/oracle2700_speed.json"),
            "bogie": Path("analysis/output/b2pair_elliptic/oracle2700_bogie.json"),
            "common4": Path("analysis/output/b2pair_elliptic/oracle2700_common4.json"),
            "common4_elliptic": Path(
                "analysis/output/b2pair_elliptic/oracle2700_common4_elliptic.json")}
#: ``--tell common4``: what a perfect identification gives (``calibrate`` identifies
#: these four; every other parameter at Table 1), the bank's box narrowed to 3 %.
COMMON4 = ("c_b", "k_b", "m_b", "J_btheta")
COMMON4_MISMATCH = 0.03
POINTS = ("B21", "B22")
#: ``--max-speed`` at or above this: every speed (``_path``'s other file names).
ALL_SPEEDS = 1000.0
STAGES = ("faulty", "extra", "healthy0", "healthy1")


def true_params(rec) -> BogieParameters:
    labels = record_labels(rec)
    return BogieParameters.from_dict({k[6:]: float(v) for k, v in labels.items()
                                      if k.startswith("param_") and k != "param_track_factor"})


def _oracle(rec, true_speed: float, tolerance: float, tell: str | None):
    """The bank and the record it scores for one oracle."""
    if tell in ("common4", "common4_elliptic"):
        truth = true_params(rec)
        params = BogieParameters().with_changes(**{n: getattr(truth, n) for n in COMMON4})
        extra = {"lowpass": "elliptic"} if tell == "common4_elliptic" else {}
        return (KalmanDetector(points=POINTS, params=params, mismatch=COMMON4_MISMATCH,
                               tolerance=tolerance, margin=0.0, **extra).fit(None), rec)
    if tell == "speed":
        return (KalmanDetector(points=POINTS, margin=0.0).fit(None),
                dataclasses.replace(rec, speed_kmh=true_speed))
    det = KalmanDetector(points=POINTS, params=true_params(rec), mismatch=0.0,
                         tolerance=tolerance, margin=0.0).fit(None)
    return det, (rec if tell == "bogie" else dataclasses.replace(rec, speed_kmh=true_speed))


def _path(tolerance: float, tell: str | None, seed: int = 2700, max_speed: float = 75.0,
          part: tuple[int, int] = (0, 1)) -> Path:
    if max_speed < ALL_SPEEDS and seed != 2700:
        return OUT.parent / f"oracle{seed}_{tell or 'corners'}.json"
    if max_speed < ALL_SPEEDS:
        return OUT_TOLD[tell] if tell else (OUT_CORNERS if tolerance else OUT)
    told = f"_{tell}" if tell else ""
    return OUT.parent / f"oracle{seed}_all{told}_part{part[0]}of{part[1]}.json"


def _stored(stage: str, seed: int) -> dict:
    """The installed bank's statistics of a stage, as scored before."""
    if seed == 2700:
        path = p640.OUT / f"B21,B22_{stage}.json"
    else:
        path = Path(f"analysis/output/b2pair_fine/heldout{seed}_installed_{stage}_part0of1.json")
    return json.loads(path.read_text())["records"]


def run(max_speed: float, tolerance: float = 0.0, tell: str | None = None, seed: int = 2700,
        part: tuple[int, int] = (0, 1)) -> None:
    out = {"max_speed_kmh": max_speed, "tolerance": tolerance, "tell": tell or "both",
           "seed": seed, "records": []}
    k = 0
    for stage in STAGES:
        stored = _stored(stage, seed)
        records = p640.stage_records(stage, Path("/tmp/pairs640-cache"), seed)
        for i, rec in enumerate(records):
            k += 1
            if (k - 1) % part[1] != part[0]:
                continue
            labels = record_labels(rec)
            true_speed = float(labels["true_speed_kmh"])
            if true_speed >= max_speed or (stored["failed"][i] != "none"
                                           and stored["remaining"][i] > 0.41):
                continue
            det, scored = _oracle(rec, true_speed, tolerance, tell)
            prof = det._scan([scored])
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
    path = _path(tolerance, tell, seed, max_speed, part)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))


def report(corners: bool = False, tell: str | None = None, seed: int = 2700) -> str:
    d = json.loads(_path(0.05 if corners else 0.0, tell, seed).read_text())
    rows = d["records"]
    margin = POINT_SET_MARGINS[POINTS]
    healthy = [r for r in rows if r["failed"] == "none"]
    faulty = [r for r in rows if r["failed"] != "none"]
    h_inst = max(r["installed"] for r in healthy)
    h_orac = max(r["oracle"] for r in healthy)
    told = {"speed": "true speed only (the installed bank otherwise)",
            "bogie": "bogie only (the logged speed), the corners profiled",
            "common4": "c_b, k_b, m_b, J_btheta only (the rest at Table 1; a 3 % box; the "
                       "logged speed)",
            "common4_elliptic": "c_b, k_b, m_b, J_btheta only (the rest at Table 1; a 3 % "
                                "box; the logged speed), the elliptic band limit"}.get(tell) or (
        "bogie and speed, the corners profiled" if corners else
        "bogie and speed, the corners taken at 1")
    lines = [f"# B21,B22 below {d['max_speed_kmh']:g} km/h on seed {d.get('seed', 2700)}: "
             "installed bank "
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


def report_all(seed: int, tell: str | None = None) -> str:
    """Every speed: the second oracle (or ``tell``'s) against the installed bank, one seed
    or (0) both."""
    seeds = (2700, 2819) if seed == 0 else (seed,)
    told = f"_{tell}" if tell else ""
    rows = [r for s in seeds
            for f in sorted(OUT.parent.glob(f"oracle{s}_all{told}_part*.json"))
            for r in json.loads(f.read_text())["records"]]
    margin = POINT_SET_MARGINS[POINTS]
    healthy = [r for r in rows if r["failed"] == "none"]
    faulty = [r for r in rows if r["failed"] != "none"]
    top = sorted((r["oracle"] for r in healthy), reverse=True)
    inst_top = sorted((r["installed"] for r in healthy), reverse=True)
    what = ("told c_b, k_b, m_b and J_btheta (the rest at Table 1), a 3 % box, the logged "
            "speed" if tell == "common4" else
            "told each record's bogie and true speed, the corners profiled")
    lines = [f"# B21,B22 at every speed, seed(s) {', '.join(map(str, seeds))}: installed bank "
             f"against an oracle {what}",
             "", f"{len(healthy)} healthy records: largest statistics installed "
             f"{', '.join(f'{v:+.4f}' for v in inst_top[:3])}, oracle "
             f"{', '.join(f'{v:+.4f}' for v in top[:3])}; false alarms at the installed "
             f"margin {margin:.4f}: installed {sum(v > margin for v in inst_top)}, oracle "
             f"{sum(v > margin for v in top)}.", "",
             "Right damper (statistic above the margin and the failed damper ranked first):", "",
             "| level | speeds | records | installed at its margin | oracle at the installed "
             "margin | oracle above its largest healthy |", "| --- | --- | --- | --- | --- | --- |"]
    for level in (0.0, 0.2, 0.4):
        for name, lo, hi in (("all", 0.0, 1e9), ("below 75 km/h", 0.0, 75.0),
                             ("75 km/h and above", 75.0, 1e9)):
            sel = [r for r in faulty if abs(r["remaining"] - level) < 1e-9
                   and lo <= r["speed_kmh"] < hi]
            inst = sum(r["installed"] > margin and r["installed_best"] == r["failed"]
                       for r in sel)
            at_m = sum(r["oracle"] > margin and r["oracle_best"] == r["failed"] for r in sel)
            at_top = sum(r["oracle"] > top[0] and r["oracle_best"] == r["failed"] for r in sel)
            lines.append(f"| {level:g} | {name} | {len(sel)} | {inst} | {at_m} | {at_top} |")
    lines += ["", "Misses of either bank at 0-0.2 (statistic, damper ranked first):", "",
              "| failed | level | speed [km/h] | samples | installed | oracle |",
              "| --- | --- | --- | --- | --- | --- |"]
    for r in sorted(faulty, key=lambda r: (r["remaining"], r["speed_kmh"])):
        ok_i = r["installed"] > margin and r["installed_best"] == r["failed"]
        ok_o = r["oracle"] > margin and r["oracle_best"] == r["failed"]
        if r["remaining"] < 0.3 and not (ok_i and ok_o):
            lines.append(f"| {r['failed']} | {r['remaining']:g} | {r['speed_kmh']:.1f} | "
                         f"{r['n']} | {r['installed']:+.4f} ({r['installed_best']}) | "
                         f"{r['oracle']:+.4f} ({r['oracle_best']}) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-speed", type=float, default=75.0)
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--corners", action="store_true",
                    help="profile the corners' +/-5 %% (tolerance 0.05) as the installed bank")
    ap.add_argument("--seed", type=int, default=2700,
                    help="2700 or 2819 (with --report and --max-speed 1000: 0 for both)")
    ap.add_argument("--part", default="0/1", help="K/N: every N-th record from the K-th")
    ap.add_argument("--tell", choices=sorted(OUT_TOLD),
                    help="tell the bank only the true speed, or only the bogie")
    args = ap.parse_args(argv)
    corners = args.corners or args.tell is not None or args.max_speed >= ALL_SPEEDS
    if args.report and args.max_speed >= ALL_SPEEDS:
        print(report_all(args.seed, args.tell))
    elif args.report:
        print(report(corners, args.tell, args.seed))
    else:
        k, n = (int(v) for v in args.part.split("/"))
        run(args.max_speed, 0.05 if corners else 0.0, args.tell, args.seed, (k, n))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
