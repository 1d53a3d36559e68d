"""One bogie unlike Table 1, calibrated on its own healthy runs, then judged against itself.

The bogie: each of ``MISMATCHED`` (masses, inertias, k_b, c_b, track and contact
stiffness and damping) drawn once, uniform within +/-10 % of Table 1 (seed
``--bogie-seed``); the geometry (a_b, b, e) is the vehicle file's, as drawings give it.
Every record of it runs under the hard conditions of ``hard_conditions.py``
(Gaussian track, sigma 1.0-2.5 mm, cross-level 0.5-1.0 mm, each healthy corner's
damper and spring within +/-5 %, sensor noise 0.03 m/s^2, 60-160 km/h), 1.2 km
simulated, about 1 km after the lead-in.

Calibration: ``--n-calibration`` healthy runs (seed ``--seed``), through
``damperwatch.detectors.calibration.calibrate``.  Test: ``--n-healthy`` healthy
runs and ``--n-per-cell`` runs per damper and level (seed ``--seed + 1``, never
seen by the calibration), scored by the calibrated detector and by the Table 1
default.

Usage::

    python analysis/calibrated_bogie.py [--n-calibration 30] [--n-healthy 300]
        [--n-per-cell 10] [--jobs 2] [-o analysis/output/calibrated_bogie.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from damperwatch.detectors import make_detector
from damperwatch.detectors.calibration import calibrate
from damperwatch.records import Record
from damperwatch.simulators import CORNERS, BogieParameters, DamperState, TrackSettings, simulate

LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
SENSOR_NOISE = 0.03
MISMATCHED = ("m_b", "J_btheta", "J_bphi", "m_w", "k_b", "c_b", "k_r", "c_r", "k_H")
LENGTH = 1200.0


def the_bogie(seed: int, spread: float = 0.10) -> BogieParameters:
    """Table 1 with each of ``MISMATCHED`` scaled by a uniform factor in 1 +/- ``spread``."""
    rng = np.random.default_rng(seed)
    nominal = BogieParameters()
    return nominal.with_changes(**{n: getattr(nominal, n) * float(rng.uniform(1 - spread,
                                                                             1 + spread))
                                   for n in MISMATCHED})


def run(params: BogieParameters, label: str, level: float, seed: int) -> Record:
    """One hard-condition run of the bogie (every random choice from ``seed``)."""
    rng = np.random.default_rng(seed)
    speed = float(rng.uniform(60.0, 160.0))
    sigma = float(rng.uniform(1.0e-3, 2.5e-3))
    cross = float(rng.uniform(0.5e-3, 1.0e-3))
    damping = {c: float(rng.uniform(0.95, 1.05)) for c in CORNERS}
    stiffness = {c: float(rng.uniform(0.95, 1.05)) for c in CORNERS}
    if label != "none":
        damping[label] = level
    state = DamperState(damping, stiffness, allow_above_one=True)
    track = TrackSettings(length=LENGTH, sigma=sigma, synthesis="gaussian",
                          cross_level_sigma=cross)
    rec = simulate(speed, state, params, track=track, seed=int(rng.integers(2**31)))
    noisy = rec.accelerations + SENSOR_NOISE * rng.standard_normal(rec.accelerations.shape)
    return Record(noisy, rec.fs, rec.channels, rec.speed_kmh, rec.analysis_start,
                  {"label": label, "level": level})


def runs(params, jobs_list, seed):
    seeds = np.random.SeedSequence(seed).generate_state(len(jobs_list))
    return [run(params, lab, lv, int(s)) for (lab, lv), s in zip(jobs_list, seeds)]


def _detect(det, records, n_jobs):
    from joblib import Parallel, delayed

    def one(chunk):
        return [d.to_dict() for d in det.detect(chunk)]

    chunks = [records[i::n_jobs] for i in range(n_jobs)]
    parts = Parallel(n_jobs=n_jobs)(delayed(one)(c) for c in chunks)
    out = [None] * len(records)
    for i, part in enumerate(parts):
        for j, d in enumerate(part):
            out[i + j * n_jobs] = d
    return out


def summarise(records, dets) -> dict:
    truth = np.array([r.metadata["label"] for r in records])
    level = np.array([r.metadata["level"] for r in records])
    got = np.array([d["damper"] for d in dets])
    rem = np.array([d["remaining_fraction"] for d in dets])
    healthy = truth == "none"
    out = {"n_healthy": int(healthy.sum()),
           "false_alarms": int(np.sum(got[healthy] != "none")),
           "false_alarm_rate": float(np.mean(got[healthy] != "none")), "levels": {}}
    for lv in LEVELS:
        sel = (~healthy) & np.isclose(level, lv)
        ok = got[sel] == truth[sel]
        out["levels"][f"{lv:.1f}"] = {
            "n": int(sel.sum()), "right": int(ok.sum()), "right_rate": float(ok.mean()),
            "severity_mae": float(np.mean(np.abs(rem[sel][ok] - lv))) if ok.any() else None}
    low = (~healthy) & (level <= 0.6 + 1e-9)
    out["right_at_or_below_0.6"] = {"n": int(low.sum()),
                                    "right": int(np.sum(got[low] == truth[low]))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-calibration", type=int, default=30)
    ap.add_argument("--n-healthy", type=int, default=300)
    ap.add_argument("--n-per-cell", type=int, default=10)
    ap.add_argument("--bogie-seed", type=int, default=7)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--rule", choices=["halves", "tail"], default="halves",
                    help="margin rule of calibrate()")
    ap.add_argument("--test-seed", type=int, default=None,
                    help="seed of the test runs (default --seed + 1)")
    ap.add_argument("--identified", metavar="JSON",
                    help="reuse the bogie identified in an earlier output (skip step 1)")
    ap.add_argument("--no-table1", action="store_true",
                    help="do not score the Table 1 default detector")
    ap.add_argument("-o", "--output", default="analysis/output/calibrated_bogie.json")
    args = ap.parse_args(argv)

    truth = the_bogie(args.bogie_seed)
    nominal = BogieParameters()
    t0 = time.perf_counter()
    calib = runs(truth, [("none", 1.0)] * args.n_calibration, args.seed)
    if args.identified:
        earlier = json.loads(Path(args.identified).read_text())
        found = BogieParameters(**earlier["identified"])
        cal = calibrate(calib, "kalman", params=found, identify=False, rule=args.rule)
        cal.start, cal.history = nominal, earlier["history"]
    else:
        cal = calibrate(calib, "kalman", rule=args.rule)
    t_cal = time.perf_counter() - t0
    print(f"calibrated on {cal.n_records} healthy runs, {cal.distance_m / 1e3:.1f} km, in "
          f"{t_cal:.0f} s ({len(cal.history)} identification steps); margin {cal.margin:.4g}")
    print(f"{'parameter':<10} {'Table 1':>12} {'truth':>12} {'identified':>12} "
          f"{'truth/T1':>9} {'ident/T1':>9}")
    table = {}
    for name in MISMATCHED:
        a, b, c = getattr(nominal, name), getattr(truth, name), getattr(cal.params, name)
        table[name] = {"table1": a, "truth": b, "identified": c}
        print(f"{name:<10} {a:>12.5g} {b:>12.5g} {c:>12.5g} {b / a:>9.3f} {c / a:>9.3f}")

    test_jobs = [("none", 1.0)] * args.n_healthy + [
        (c, lv) for lv in LEVELS for c in CORNERS for _ in range(args.n_per_cell)]
    test_seed = args.seed + 1 if args.test_seed is None else args.test_seed
    test = runs(truth, test_jobs, test_seed)
    results = {}
    detectors = [("kalman calibrated", cal.detector)]
    if not args.no_table1:
        detectors.append(("kalman Table 1", make_detector("kalman").fit(None)))
    for name, det in detectors:
        t = time.perf_counter()
        dets = _detect(det, test, args.jobs)
        results[name] = summarise(test, dets)
        results[name]["seconds"] = time.perf_counter() - t
        results[name]["records"] = [
            {"label": r.metadata["label"], "level": r.metadata["level"],
             "speed_kmh": r.speed_kmh, **d} for r, d in zip(test, dets)]
        r = results[name]
        levels = ", ".join(f"{k}: {v['right']}/{v['n']}" for k, v in r["levels"].items())
        print(f"{name}: false alarms {r['false_alarms']}/{r['n_healthy']}; right damper "
              f"{levels}")
    out = {"settings": vars(args), "bogie_truth": truth.to_dict(),
           "identified": cal.params.to_dict(), "parameters": table, "margin": cal.margin,
           "evidence": cal.evidence.tolist(), "history": cal.history,
           "calibration_seconds": t_cal, "results": results}
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
