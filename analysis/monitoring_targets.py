"""Monitoring targets: false alarms over healthy runs, alarm delays after a damper loses damping.

One simulated vehicle (``damperwatch.monitoring.simulated``: the bogie's
parameters within +/-5 % of the model, each corner within +/-5 %), 1 km runs at
60-160 km/h on Gaussian track of unknown quality, scored by the Kalman bank.

* Calibration: ``--n-calibration`` healthy runs (their own seeds): the Kalman
  detector's margin is fitted on them (``KalmanDetector().fit``), and the
  sequential test's baseline too (condition "calibrated").
* False alarms: ``--n-healthy`` further healthy runs in one history; alarms
  counted over all four dampers.  Also with the baseline from the first
  ``--reference-runs`` runs of the history itself, as ``damperwatch trend``
  does by default (condition "self-referenced"; the reference runs are not tested).
* Delays: for each damper and level (0.8, 0.9 of its own c_b), ``--n-histories``
  histories of ``--prefix`` healthy runs (consecutive runs of the healthy set)
  then faulty runs; the delay is the number of faulty runs scored up to and
  including the one that raises the alarm on the right damper (1 = at once;
  None = not within the faulty runs simulated).

Usage::

    nice -n 10 python analysis/monitoring_targets.py [--n-healthy 1000] [--n-calibration 100]
        [--n-histories 8] [--jobs 2] [-o analysis/output/monitoring_targets.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from damperwatch.monitoring.evidence import DAMPERS, run_evidence
from damperwatch.monitoring.sequential import SequentialTest
from damperwatch.monitoring.simulated import hard_run, hard_vehicle, simulated_vehicle, vehicle_run

#: level -> target: alarm within this many faulty runs (2 is the fastest: no single-run alarm)
LEVELS = {0.0: 2, 0.2: 2, 0.4: 2, 0.8: 3, 0.9: 10}
FAULTY_RUNS = {0.0: 4, 0.2: 4, 0.4: 4, 0.8: 6, 0.9: 14}  # faulty runs simulated per history
#: The first design's levels (``--levels`` default).
DEFAULT_LEVELS = (0.8, 0.9)


#: --design choices: the first design, the frozen one, and protocol 8's candidates.
DESIGNS = ("current", "mild", "speed-spread", "bound", "speed-spread+bound")


def design_test(design: str) -> tuple[type, dict]:
    """The sequential test's class and keywords of a ``--design``."""
    if design == "mild":
        return SequentialTest, {"severe_loss": None}
    kwargs = {"baseline_bound": True} if design.endswith("bound") else {}
    if design.startswith("speed-spread"):
        from speed_spread import SpeedSpreadTest

        return SpeedSpreadTest, kwargs
    return SequentialTest, kwargs


def make_run(vehicle, seed, damper, level, run: dict):
    """One run of ``vehicle`` under ``run``'s conditions, length [m] and fs [Hz]."""
    if run["conditions"] == "hard":
        return hard_run(vehicle, seed, damper, level, length=run["length"], fs=run["fs"],
                        **run.get("changes", {}))
    return vehicle_run(vehicle, seed, damper, level, length=run["length"], fs=run["fs"])


def _score_chunk(detector, vehicle, jobs, run):
    records = [make_run(vehicle, seed, damper, level, run) for seed, damper, level in jobs]
    ev = run_evidence(detector, records)
    return [[e.remaining[d] for d in DAMPERS] for e in ev], \
        [[e.llr[d] for d in DAMPERS] for e in ev], [e.verdict for e in ev], \
        [r.speed_kmh for r in records]


def score(detector, vehicle, jobs, n_jobs, run):
    """Remaining fractions (n, 4), LLRs (n, 4), verdicts and speeds of the runs in ``jobs``."""
    from joblib import Parallel, delayed

    size = 20
    chunks = [jobs[i:i + size] for i in range(0, len(jobs), size)]
    parts = Parallel(n_jobs=n_jobs)(delayed(_score_chunk)(detector, vehicle, c, run)
                                    for c in chunks)
    return (np.array([x for p in parts for x in p[0]]), np.array([x for p in parts for x in p[1]]),
            [x for p in parts for x in p[2]], [x for p in parts for x in p[3]])


def run_speed(seed: int) -> float:
    """A run's speed [km/h]: the first draw of :func:`vehicle_run` from its seed."""
    return float(np.random.default_rng(seed).uniform(60.0, 160.0))


def delay(test: SequentialTest, prefix: np.ndarray, faulty: np.ndarray, damper: str,
          speeds: np.ndarray, verdicts=None):
    """Faulty runs up to the right damper's alarm (None: none), and any wrong alarms."""
    trends = test.run(np.vstack([prefix, faulty]), speed_kmh=speeds, verdicts=verdicts)
    n0 = len(prefix)
    j = DAMPERS.index(damper)
    early = sum(1 for t in trends[j].alarms if t < n0)
    # Wrong alarms here count the healthy prefix's too (a false alarm in it).
    wrong = sum(len(tr.alarms) for k, tr in enumerate(trends) if k != j)
    return first_alarm(trends, damper, n0)[0], early, wrong


def first_alarm(trends, damper: str, n0: int) -> tuple[int | None, str | None, int]:
    """Faulty runs up to the right damper's first alarm (None: none), the damper whose
    alarm came first after ``n0`` (None: none), and the wrong dampers' alarms after ``n0``."""
    j = DAMPERS.index(damper)
    hits = [t for t in trends[j].alarms if t >= n0]
    firsts = [(min(a for a in tr.alarms if a >= n0), DAMPERS[k]) for k, tr in enumerate(trends)
              if any(a >= n0 for a in tr.alarms)]
    wrong = sum(1 for k, tr in enumerate(trends) if k != j for a in tr.alarms if a >= n0)
    return (hits[0] - n0 + 1 if hits else None), (min(firsts)[1] if firsts else None), wrong


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle-seed", type=int, default=1)
    ap.add_argument("--seed", type=int, default=2026, help="seed of the runs")
    ap.add_argument("--n-healthy", type=int, default=1000)
    ap.add_argument("--n-calibration", type=int, default=100)
    ap.add_argument("--n-histories", type=int, default=8)
    ap.add_argument("--prefix", type=int, default=10)
    ap.add_argument("--reference-runs", type=int, default=50)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("-o", "--output", default="analysis/output/monitoring_targets.json")
    ap.add_argument("--points", default="B11,B12,B21,B22",
                    help="the Kalman bank's points, comma-separated")
    ap.add_argument("--conditions", choices=("monitoring", "hard"), default="monitoring",
                    help="monitoring: simulated_vehicle / vehicle_run (+/-5 %%); hard: the "
                         "hard conditions' bogie family and per-run draws (hard_vehicle, hard_run)")
    ap.add_argument("--levels", default=",".join(map(str, DEFAULT_LEVELS)),
                    help=f"fault levels, comma-separated, among {sorted(LEVELS)}")
    ap.add_argument("--length", type=float, default=1000.0, help="run length [m]")
    ap.add_argument("--fs", type=float, default=500.0, help="sampling rate [Hz]")
    ap.add_argument("--change", default="{}", metavar="JSON",
                    help="hard conditions only: DatasetSpec fields changed for the vehicle "
                         "and its runs, e.g. '{\"speed_error\": 0.05}'")
    ap.add_argument("--installed-margin", action="store_true",
                    help="score with the installed margin (fit(None), as damperwatch score "
                         "does) instead of one fitted on the calibration runs")
    ap.add_argument("--design", choices=DESIGNS, default="current",
                    help="current: SequentialTest's defaults (mild and severe loss, the "
                         "verdict gate); mild: the first design (the mild loss alone, no gate); "
                         "speed-spread: protocol 8's candidate (analysis/speed_spread.py); "
                         "bound: the baseline at its confidence bound; or both")
    ap.add_argument("--reanalyse", metavar="JSON",
                    help="rerun the sequential test on the runs stored in an earlier output "
                         "(same vehicle, seeds and sizes) instead of simulating and scoring")
    args = ap.parse_args(argv)

    from damperwatch.detectors.kalman import KalmanDetector

    t0 = time.perf_counter()
    changes = json.loads(args.change)
    if changes and args.conditions != "hard":
        ap.error("--change needs --conditions hard")
    run = {"conditions": args.conditions, "length": args.length, "fs": args.fs,
           "changes": changes}
    points = tuple(args.points.split(","))
    levels = [float(x) for x in args.levels.split(",")]
    vehicle = hard_vehicle(args.vehicle_seed, **changes) if args.conditions == "hard" else \
        simulated_vehicle(args.vehicle_seed)
    faults = [(d, lv) for lv in levels for d in DAMPERS]
    n_fault = args.n_histories * sum(FAULTY_RUNS[lv] for _, lv in faults)
    seeds = [int(s) for s in np.random.SeedSequence(args.seed).generate_state(
        args.n_calibration + args.n_healthy + n_fault)]
    cal_jobs = [(s, None, 1.0) for s in seeds[:args.n_calibration]]
    healthy_jobs = [(s, None, 1.0) for s in
                    seeds[args.n_calibration:args.n_calibration + args.n_healthy]]
    fault_jobs, k = [], args.n_calibration + args.n_healthy
    for d, lv in faults:
        for _ in range(args.n_histories * FAULTY_RUNS[lv]):
            fault_jobs.append((seeds[k], d, lv))
            k += 1

    if args.reanalyse:
        # The test's parameters changed after scoring: rerun the decision on the stored runs.
        old = json.loads(Path(args.reanalyse).read_text())
        pr = old["per_run"]
        cal_r = np.array(pr["calibration_remaining"])
        cal_speed = pr.get("calibration_speed") or [run_speed(j[0]) for j in cal_jobs]
        h_r, h_llr, h_speed = (np.array(pr["healthy_remaining"]), np.array(pr["healthy_llr"]),
                               pr["healthy_speed"])
        fault_jobs = [tuple(j) for j in pr["fault_jobs"]]
        f_r, f_llr = np.array(pr["faulty_remaining"]), np.array(pr["faulty_llr"])
        f_speed = pr.get("faulty_speed") or [run_speed(j[0]) for j in fault_jobs]
        margin, single_fa = old["detector_margin"], old["single_run_false_alarms"]
        h_verdict = pr.get("healthy_verdict")
        f_verdict = pr.get("faulty_verdict")
        single = {k: [r["single_run_detected"] for r in rows]
                  for k, rows in old["delays"].items()}
    else:
        # Calibration: the detector's margin on the vehicle's healthy runs, then its evidence.
        cal_records = [make_run(vehicle, *j, run) for j in cal_jobs]
        detector = KalmanDetector(points=points).fit(
            None if args.installed_margin else cal_records)
        del cal_records
        cal_r, _, _, cal_speed = score(detector, vehicle, cal_jobs, args.jobs, run)
        margin = detector.margin_
        print(f"calibration: {len(cal_jobs)} runs, margin {margin:.5f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        h_r, h_llr, h_verdict, h_speed = score(detector, vehicle, healthy_jobs, args.jobs, run)
        print(f"healthy: {len(healthy_jobs)} runs ({time.perf_counter() - t0:.0f} s)",
              flush=True)
        f_r, f_llr, f_verdict, f_speed = score(detector, vehicle, fault_jobs, args.jobs, run)
        print(f"faulty: {len(fault_jobs)} runs ({time.perf_counter() - t0:.0f} s)", flush=True)
        single_fa = int(sum(v != "none" for v in h_verdict))
        single = None

    h_speed, f_speed = np.asarray(h_speed), np.asarray(f_speed)
    Test, design = design_test(args.design)

    healthy_verdicts = None if h_verdict is None else list(h_verdict)

    def gate(verdicts):  # the first design runs without the verdict gate
        return None if args.design == "mild" or verdicts is None else list(verdicts)

    def history_verdicts(lo: int, hi: int, faulty: slice):
        """Verdicts of healthy runs lo..hi-1 then of the faulty runs, gated (None: none)."""
        if healthy_verdicts is None or f_verdict is None:
            return None
        return gate(healthy_verdicts[lo:hi] + list(f_verdict[faulty]))

    test = Test(**design).fit(cal_r, speed_kmh=cal_speed)
    result = {"vehicle_seed": args.vehicle_seed, "seed": args.seed, "points": list(points),
              "run": run, "installed_margin": args.installed_margin,
              "levels": levels, "design": args.design,
              "vehicle": {"params": vehicle.params.to_dict(), "damping": vehicle.damping,
                          "stiffness": vehicle.stiffness},
              "slope": dict(zip(DAMPERS, test.slope_.tolist())),
              "test": test.get_params(), "threshold_nats": test.threshold_,
              "baseline": dict(zip(DAMPERS, test.baseline_.tolist())),
              "scale": dict(zip(DAMPERS, test.scale_.tolist())),
              "detector_margin": margin, "n_calibration": len(cal_r),
              "single_run_false_alarms": single_fa, "conditions": {}}

    # False alarms, calibrated baseline.
    trends = test.run(h_r, speed_kmh=h_speed, verdicts=gate(h_verdict))
    fa = {d: t.alarms for d, t in zip(DAMPERS, trends)}
    result["conditions"]["calibrated"] = {
        "n_healthy_runs": len(h_r), "false_alarms": sum(map(len, fa.values())),
        "false_alarm_runs": fa,
        "max_statistic_over_threshold": float(max(t.statistic.max() for t in trends)
                                              / test.threshold_),
        "watch_runs": int(sum((t.status == "watch").sum() for t in trends))}
    # False alarms, self-referenced: the history's first runs as the baseline.
    m = args.reference_runs
    self_test = Test(**design).fit(h_r[:m], speed_kmh=h_speed[:m])
    trends = self_test.run(h_r, start=m, speed_kmh=h_speed, verdicts=gate(h_verdict))
    fa = {d: t.alarms for d, t in zip(DAMPERS, trends)}
    result["conditions"]["self-referenced"] = {
        "reference_runs": m, "n_healthy_runs": len(h_r) - m,
        "false_alarms": sum(map(len, fa.values())), "false_alarm_runs": fa}

    # Delays.
    delays = {}
    k = 0
    for d, lv in faults:
        rows = []
        for h in range(args.n_histories):
            n = FAULTY_RUNS[lv]
            faulty, fv = f_r[k:k + n], f_speed[k:k + n]
            k += n
            start = (h * 97) % (len(h_r) - args.prefix - m)
            prefix = h_r[start:start + args.prefix]
            pv = h_speed[start:start + args.prefix]
            cal = delay(test, prefix, faulty, d, np.concatenate([pv, fv]),
                        history_verdicts(start, start + args.prefix, slice(k - n, k)))
            ref = h_r[start:start + m + args.prefix]  # self-referenced: its own first m runs
            rv = h_speed[start:start + m + args.prefix]
            st = Test(**design).fit(ref[:m], speed_kmh=rv[:m])
            trends = st.run(np.vstack([ref, faulty]), start=m,
                            speed_kmh=np.concatenate([rv, fv]),
                            verdicts=history_verdicts(start, start + m + args.prefix,
                                                      slice(k - n, k)))
            self_delay, self_first, self_wrong = first_alarm(trends, d, len(ref))
            detected = single[f"{d}@{lv}"][h] if single is not None else int(sum(
                v == d for v in f_verdict[k - n:k]))
            rows.append({"calibrated": cal[0], "calibrated_wrong_alarms": cal[2],
                         "self_referenced": self_delay, "self_referenced_first": self_first,
                         "self_referenced_wrong_alarms": self_wrong,
                         "single_run_detected": detected, "faulty_runs": n})
        delays[f"{d}@{lv}"] = rows
    result["delays"] = delays
    summary = {}
    for lv in levels:
        target = LEVELS[lv]
        for cond in ("calibrated", "self_referenced"):
            ds = [r[cond] for d in DAMPERS for r in delays[f"{d}@{lv}"]]
            ok = [x is not None and x <= target for x in ds]
            summary[f"{lv}/{cond}"] = {
                "target_runs": target, "histories": len(ds),
                "within_target": int(sum(ok)),
                "median_delay": float(np.median([x if x is not None else np.inf
                                                 for x in ds])),
                "max_delay": None if any(x is None for x in ds) else int(max(ds)),
                "histories_with_wrong_alarms": int(sum(
                    r[f"{cond}_wrong_alarms"] > 0 for d in DAMPERS
                    for r in delays[f"{d}@{lv}"])),
                "per_damper_max": {d: (None if any(r[cond] is None
                                                   for r in delays[f"{d}@{lv}"]) else
                                       max(r[cond] for r in delays[f"{d}@{lv}"]))
                                   for d in DAMPERS}}
        summary[f"{lv}/single_run_detection"] = {
            "runs": sum(r["faulty_runs"] for d in DAMPERS for r in delays[f"{d}@{lv}"]),
            "detected": sum(r["single_run_detected"] for d in DAMPERS
                            for r in delays[f"{d}@{lv}"])}
    result["summary"] = summary
    result["per_run"] = {"calibration_remaining": cal_r.tolist(),
                         "healthy_remaining": h_r.tolist(), "healthy_llr": h_llr.tolist(),
                         "healthy_speed": h_speed.tolist(), "calibration_speed": cal_speed,
                         "faulty_speed": f_speed.tolist(), "faulty_remaining": f_r.tolist(),
                         "faulty_llr": f_llr.tolist(), "fault_jobs": fault_jobs,
                         "healthy_verdict": h_verdict, "faulty_verdict": f_verdict}
    result["seconds"] = time.perf_counter() - t0
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1, default=float))
    print(json.dumps({k: result[k] for k in ("threshold_nats", "baseline", "scale",
                                              "single_run_false_alarms")}, default=float))
    for name, cond in result["conditions"].items():
        print(name, {k: v for k, v in cond.items() if k != "false_alarm_runs"})
    for name, s in summary.items():
        print(name, s)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
