"""Time to score one 2 km record with each detector, and the feature step against the
baseline a researcher would write.

1. Scoring: 2 km records at 140 km/h, 500 Hz, under the hard conditions
   (``hard_conditions_spec``: Gaussian track, cross-level, tolerances, every
   parameter off the model, noise; the speed given exactly, so that all
   records share one speed and the per-speed models) with damper 21 at 0.4 of
   c_b; ``detect`` on one record at a time with each registered detector.
   "cold" is the first call in the process (model-based detectors build and
   cache their models for the speed); "warm" the median of calls on other
   records at the same speed (each a new record, so no per-record memo helps).
   The classifier is trained first on a small hard-conditions dataset (its
   training time is printed too).  Side by side with the Kalman detector's
   default steady-state path: the same detector on its filterpy baseline
   (``method="filterpy"``, filterpy's ``KalmanFilter`` predict/update loop;
   see ``bench_kalman.py``), in the same run, with the ratio.  And the
   Kalman detector before ("kalman, before": the detector of commit
   ``BEFORE_REVISION``, main before round kspeed2, taken from git into a
   temporary directory; ``--before REV`` for another) and now, each in a
   fresh process on the same records, alternately twice (before, now,
   before, now; warm: the median over both rounds), with the speed-up in
   wall and CPU time; these rows run whenever the "kalman" row does
   (``--only kalman``) or with ``--only before``.  The in-process "kalman"
   row empties the Kalman caches first, so that its cold call builds its own
   models.  Also timed:
   :func:`~damperwatch.detectors.speed.estimate_speed` (the speed from the
   front-rear delay) on the same records.
2. Features: :class:`~damperwatch.detectors.features.RecordFeatures` takes one
   short-time Fourier transform of all points and forms every cross-spectrum
   from it.  The baseline computes the same Welch cross-spectral matrix with
   ``scipy.signal.csd`` pair by pair (the usual way); both are checked equal
   (relative difference printed) before they are timed.

3. The repeated bogie (``--only fleet``): one test bogie off the model, healthy 2 km
   records at 140 km/h scored one at a time in one process, before and now in fresh
   processes alternately (``_FLEET_TIMER``): the first record, the next ones (new
   records of the same bogie: the models of their delay, cross-level, noise and
   second-pass bogie are built once, then kept), the models built per record, and
   the same records once more (every model built).  Then processes in turn with the
   opt-in filter store (``DAMPERWATCH_KALMAN_CACHE``,
   :mod:`~damperwatch.detectors.filter_store`): one process fills it, a second
   scores other records of the bogie with and without it.

4. The healthy grid (``--only grid``): the four corners' bank with and without
   ``healthy_grid`` on records it rescores (the gate opened for the run), cold and warm.

Usage: ``python benchmarks/bench_detectors.py [--repeats N] [--json FILE]``.
The figures depend on the machine's load: run it on an otherwise idle machine,
and compare ratios measured in one run rather than absolute times.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.signal

from damperwatch.datasets.generate import record_for
from damperwatch.detectors import kalman
from damperwatch.detectors.evaluation import hard_conditions_spec
from damperwatch.detectors.features import RecordFeatures, cross_spectra
from damperwatch.detectors.registry import available_detectors, make_detector
from damperwatch.detectors.speed import estimate_speed
from damperwatch.simulators.dofs import POINTS


def _records(speed: float, n: int, seed: int):
    """n hard-condition records at one speed, the first with damper 21 at 0.4."""
    spec = hard_conditions_spec(speeds=(speed,), speed_error=0.0, realisations=n, seed=seed)
    first = next(i for i in range(spec.n_records)
                 if spec.cell(i)["state"].failed == "21" and spec.cell(i)["state"].level == 0.4)
    return [record_for(spec, first + k) for k in range(n)]


def _timed(fn, repeats: int) -> tuple[float, float, object]:
    """Cold time, median warm time, and the first call's result."""
    start = time.perf_counter()
    first = fn(0)
    cold = time.perf_counter() - start
    warm = []
    for k in range(1, repeats + 1):
        start = time.perf_counter()
        fn(k)
        warm.append(time.perf_counter() - start)
    return cold, statistics.median(warm), first


#: The "kalman, before" revision: main as round kspeed2 found it (254299c), so that the
#: Kalman rows compare this checkout's detector with main's, side by side in one run.
#: (The commit before all the Kalman speed work of issue 8 was 57cd691.)
BEFORE_REVISION = "254299c"

#: Times the Kalman detector of whatever damperwatch is importable, on the records of
#: ``_records(speed, n, seed)``; prints one JSON line.
_KALMAN_TIMER = r"""
import json, statistics, sys, time
from damperwatch.datasets.generate import record_for
from damperwatch.detectors.evaluation import hard_conditions_spec
from damperwatch.detectors.registry import make_detector
speed, n, seed = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
spec = hard_conditions_spec(speeds=(speed,), speed_error=0.0, realisations=n, seed=seed)
first = next(i for i in range(spec.n_records)
             if spec.cell(i)["state"].failed == "21" and spec.cell(i)["state"].level == 0.4)
records = [record_for(spec, first + k) for k in range(n)]
det = make_detector("kalman").fit(None)
times, cpu, verdicts = [], [], []
for r in records:
    start, start_cpu = time.perf_counter(), time.process_time()
    verdicts.append(det.detect([r])[0])
    times.append(time.perf_counter() - start)
    cpu.append(time.process_time() - start_cpu)
print(json.dumps({"cold_s": times[0], "warm": times[1:], "cold_cpu_s": cpu[0],
                  "warm_cpu": cpu[1:], "damper": verdicts[0].damper,
                  "remaining_fraction": verdicts[0].remaining_fraction}))
"""

#: The repeated-bogie case: one test bogie off the model (c_b +5 %, k_b -3 %, m_b +4 %,
#: J_btheta -2 %: the second pass runs), healthy, 2 km at 140 km/h and 500 Hz, each
#: record a new Gaussian track (cross-level 0.5 mm) and new sensor noise (0.02 m/s^2),
#: scored one at a time by one detector in one process, as a fleet's records of one
#: bogie are.  Prints one JSON line with the time, the CPU time and the models built
#: (the compact-filter cache's misses) per record, then the same for the same records
#: scored a second time (every model built already: what is left once a fleet's
#: combinations of delay, cross-level, noise and second-pass bogie are all built).
_FLEET_TIMER = r"""
import json, sys, time
from dataclasses import replace
import numpy as np
from damperwatch.detectors import kalman
from damperwatch.detectors.registry import make_detector
from damperwatch.simulators import BogieParameters, DamperState, simulate
from damperwatch.simulators.track import TrackSettings
speed, n, seed = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
p = BogieParameters()
p = p.with_changes(c_b=p.c_b * 1.05, k_b=p.k_b * 0.97, m_b=p.m_b * 1.04,
                   J_btheta=p.J_btheta * 0.98)
track = TrackSettings(length=2000.0, synthesis="gaussian", cross_level_sigma=0.5e-3)
records = []
for k in range(n):
    r = simulate(speed, DamperState(), params=p, track=track, seed=seed + k, fs=500.0)
    noise = np.random.default_rng(seed + k).normal(0.0, 0.02, r.accelerations.shape)
    records.append(replace(r, accelerations=r.accelerations + noise))
try:  # the opt-in filter store (round kspeed): its reads are not builds
    from damperwatch.detectors.filter_store import filter_store
except ImportError:
    def filter_store():
        return None
store = filter_store()
det = make_detector("kalman").fit(None)
times, cpu, builds, verdicts = [], [], [], []
for r in records:
    misses = kalman._modal_filter.cache_info().misses - (store.hits if store else 0)
    start, start_cpu = time.perf_counter(), time.process_time()
    verdicts.append(det.detect([r])[0].damper)
    times.append(time.perf_counter() - start)
    cpu.append(time.process_time() - start_cpu)
    builds.append(kalman._modal_filter.cache_info().misses - (store.hits if store else 0)
                  - misses)
again, again_cpu = [], []  # the same records once more: every model already built
for r in records:
    start, start_cpu = time.perf_counter(), time.process_time()
    det.detect([r])
    again.append(time.perf_counter() - start)
    again_cpu.append(time.process_time() - start_cpu)
print(json.dumps({"times": times, "cpu": cpu, "builds": builds, "verdicts": verdicts,
                  "again": again, "again_cpu": again_cpu}))
"""


def _kalman_in_fresh_process(revision: str | None, speed: float, n: int, seed: int,
                             timer: str = _KALMAN_TIMER, env: dict | None = None) -> dict:
    """Run ``timer`` (``_KALMAN_TIMER``) on the package of ``revision`` (None: this
    checkout), with ``env`` added to the environment."""
    here = Path(__file__).resolve().parent
    with tempfile.TemporaryDirectory() as tmp:
        root = str(here.parent)
        if revision is not None:
            archive = subprocess.run(["git", "-C", root, "archive", revision, "damperwatch"],
                                     capture_output=True, check=True).stdout
            with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
                try:
                    tar.extractall(tmp, filter="data")
                except TypeError:  # Python without tarfile filters
                    tar.extractall(tmp)
            root = tmp
        env = {**os.environ, "PYTHONPATH": root, **(env or {})}
        proc = subprocess.run([sys.executable, "-c", timer, str(speed), str(n), str(seed)],
                              env=env, cwd=tmp, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _fleet(args) -> dict | None:
    """The repeated-bogie case (``_FLEET_TIMER``), before and now, alternately."""
    runs: dict = {"before": [], "now": []}
    try:
        for _ in range(args.rounds):
            for key, rev in (("before", args.before), ("now", None)):
                runs[key].append(_kalman_in_fresh_process(rev, 140.0, args.fleet_records, 100,
                                                          timer=_FLEET_TIMER))
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"repeated bogie, before ({args.before}) and now: not available ({exc})")
        return None
    n = args.fleet_records
    print(f"\nrepeated bogie: {n} healthy records of one test bogie off the model, one "
          f"detector, fresh process each,\nalternately {args.rounds} times "
          f"(median; CPU in brackets):")
    print(f"  {'':24s} {'first [s]':>14s} {'next [s]':>14s} {'models/record':>14s} "
          f"{'all built [s]':>14s}")
    figures = {}
    for key, label in (("before", f"before ({args.before})"), ("now", "now")):
        rs = runs[key]
        f = {"first_s": statistics.median(r["times"][0] for r in rs),
             "first_cpu_s": statistics.median(r["cpu"][0] for r in rs),
             "next_s": statistics.median(t for r in rs for t in r["times"][1:]),
             "next_cpu_s": statistics.median(t for r in rs for t in r["cpu"][1:]),
             "models_per_next_record": statistics.mean(b for r in rs for b in r["builds"][1:]),
             "all_built_s": statistics.median(t for r in rs for t in r["again"]),
             "all_built_cpu_s": statistics.median(t for r in rs for t in r["again_cpu"]),
             "verdicts": rs[0]["verdicts"], "n_records": n}
        figures[key] = f
        print(f"  {label:24s} {f['first_s']:6.3f} ({f['first_cpu_s']:5.3f}) "
              f"{f['next_s']:6.3f} ({f['next_cpu_s']:5.3f}) {f['models_per_next_record']:14.1f} "
              f"{f['all_built_s']:6.3f} ({f['all_built_cpu_s']:5.3f})")
    b, w = figures["before"], figures["now"]
    ratios = {k: b[k] / w[k] for k in ("first_s", "first_cpu_s", "next_s", "next_cpu_s",
                                       "all_built_s", "all_built_cpu_s")}
    print(f"  speed-up: first {ratios['first_s']:.2f}x ({ratios['first_cpu_s']:.2f}x CPU), "
          f"next {ratios['next_s']:.2f}x ({ratios['next_cpu_s']:.2f}x CPU), all built "
          f"{ratios['all_built_s']:.2f}x ({ratios['all_built_cpu_s']:.2f}x CPU); same verdicts: "
          f"{b['verdicts'] == w['verdicts']}")
    out = {**figures, "speedup": ratios, "before_revision": args.before}
    out["store"] = _fleet_store(args)
    return out


def _fleet_store(args) -> dict | None:
    """Processes in turn on one bogie with the opt-in filter store
    (``DAMPERWATCH_KALMAN_CACHE``): a first process fills it (records of seeds 100 on),
    then a second one scores other records of the same bogie (seeds 300 on) with the
    store and, for comparison, without it."""
    from damperwatch.detectors.filter_store import ENV_VAR

    n = args.fleet_records
    with tempfile.TemporaryDirectory() as store:
        try:
            fill = _kalman_in_fresh_process(None, 140.0, n, 100, _FLEET_TIMER, {ENV_VAR: store})
            runs = {"without the store": [], "with the store": []}
            for _ in range(args.rounds):
                runs["without the store"].append(
                    _kalman_in_fresh_process(None, 140.0, n, 300, _FLEET_TIMER, {ENV_VAR: ""}))
                runs["with the store"].append(
                    _kalman_in_fresh_process(None, 140.0, n, 300, _FLEET_TIMER,
                                             {ENV_VAR: store}))
        except (OSError, subprocess.CalledProcessError) as exc:
            print(f"filter store: not available ({exc})")
            return None
    print(f"\nrepeated bogie, process after process: a first process filled the filter store "
          f"(DAMPERWATCH_KALMAN_CACHE; {sum(fill['builds'])} models for {n} records); a "
          f"second one scores {n} other records of the bogie (median of {args.rounds}):")
    figures = {}
    for key, rs in runs.items():
        f = {"first_s": statistics.median(r["times"][0] for r in rs),
             "first_cpu_s": statistics.median(r["cpu"][0] for r in rs),
             "next_s": statistics.median(t for r in rs for t in r["times"][1:]),
             "next_cpu_s": statistics.median(t for r in rs for t in r["cpu"][1:]),
             "models_per_record": statistics.mean(b for r in rs for b in r["builds"]),
             "verdicts": rs[0]["verdicts"]}
        figures[key] = f
        print(f"  {key:24s} first {f['first_s']:6.3f} ({f['first_cpu_s']:5.3f} CPU)  next "
              f"{f['next_s']:6.3f} ({f['next_cpu_s']:5.3f} CPU)  models built per record "
              f"{f['models_per_record']:5.1f}")
    a, b = figures["without the store"], figures["with the store"]
    ratios = {k: a[k] / b[k] for k in ("first_s", "first_cpu_s", "next_s", "next_cpu_s")}
    print(f"  speed-up with the store: first {ratios['first_s']:.2f}x "
          f"({ratios['first_cpu_s']:.2f}x CPU), next {ratios['next_s']:.2f}x "
          f"({ratios['next_cpu_s']:.2f}x CPU); same verdicts: {a['verdicts'] == b['verdicts']}")
    return {**figures, "speedup": ratios, "models_filled": sum(fill["builds"])}


def _healthy_grid(records, repeats: int) -> dict:
    """The four corners' bank with and without the healthy grid on records it rescores.

    Every record is put in the gate (``GRID_GATE`` opened for the run), so the figure is
    the time of a record near the margin; a record outside the gate costs the default's.
    """
    import damperwatch.detectors.healthy_grid as healthy_grid
    from damperwatch.detectors.kalman import KalmanDetector

    gate = healthy_grid.GRID_GATE
    healthy_grid.GRID_GATE = (-math.inf, math.inf)
    try:
        figures = {}
        for key, grid in (("default", False), ("grid", True)):
            det = KalmanDetector(healthy_grid=grid).fit(None)
            _clear_kalman_caches()
            cold, warm, _ = _timed(lambda k, d=det: d.decision_statistic([records[k]]),
                                   repeats)
            figures[key] = {"cold_s": cold, "warm_s": warm}
    finally:
        healthy_grid.GRID_GATE = gate
    d, g = figures["default"], figures["grid"]
    print(f"\nkalman, four corners, a record inside the healthy grid's gate (warm: median of "
          f"{repeats}):")
    for key in ("default", "grid"):
        print(f"  {key:24s} {figures[key]['cold_s']:10.3f} {figures[key]['warm_s']:10.3f}")
    print(f"  the grid costs {g['warm_s'] / d['warm_s']:.1f}x the default warm, "
          f"{g['cold_s'] / d['cold_s']:.1f}x cold")
    return {**figures, "ratio_warm": g["warm_s"] / d["warm_s"],
            "ratio_cold": g["cold_s"] / d["cold_s"]}


def _clear_kalman_caches() -> None:
    for cached in (kalman.filter_model, kalman.steady_state_filter, kalman._modal_filter,
                   kalman._noise_free_model, kalman._state_space, kalman._track_input_model):
        cached.cache_clear()


def _csd_baseline(record, points, segment_s=4.0, band=(0.5, 20.0)):
    """The Welch cross-spectral matrix, one ``scipy.signal.csd`` call per pair."""
    x = record.analysed()
    idx = [record.channels.index(p) for p in points]
    nperseg = round(segment_s * record.fs)
    n = len(points)
    S = None
    for a in range(n):
        for b in range(a, n):
            f, s = scipy.signal.csd(x[idx[a]], x[idx[b]], fs=record.fs, window="hann",
                                    nperseg=nperseg, noverlap=nperseg // 2, detrend="constant")
            if S is None:
                keep = (f >= band[0]) & (f <= band[1])
                S = np.zeros((n, n, keep.sum()), dtype=complex)
            # csd gives E[conj(X_a) X_b]; damperwatch's convention is E[X_a conj(X_b)].
            S[a, b] = np.conj(s[keep])
            S[b, a] = s[keep]
    return f[keep], S


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="warm calls (default 5)")
    parser.add_argument("--baseline-repeats", type=int, default=1,
                        help="warm calls of the filterpy baseline (about 100 s each under "
                             "load; default 1)")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument("--only", help="time only these rows, comma-separated detector "
                                       "names, 'filterpy' (the Kalman baseline), "
                                       "'before' (the Kalman detector before and now; also run "
                                       "with 'kalman'), 'fleet' and 'grid' (the healthy grid)")
    parser.add_argument("--rounds", type=int, default=2,
                        help="alternate rounds of the fresh-process before/now timings "
                             "(default 2)")
    parser.add_argument("--fleet-records", type=int, default=12,
                        help="records of the repeated-bogie case (default 12)")
    parser.add_argument("--grid-repeats", type=int, default=2,
                        help="warm calls of the healthy-grid row (about 20 s each; default 2)")
    parser.add_argument("--before", default=BEFORE_REVISION,
                        help=f"git revision of the 'before' Kalman detector "
                             f"(default {BEFORE_REVISION})")
    args = parser.parse_args(argv)
    out: dict = {"detectors": {}}

    records = _records(140.0, args.repeats + 1, seed=7)
    rec = records[0]
    print(f"record: {rec.duration:.1f} s at {rec.fs:g} Hz ({rec.n_samples} samples x "
          f"{len(rec.channels)} points), {rec.speed_kmh:g} km/h, damper 21 at 0.4 of c_b")

    # 1. Scoring one record with each detector.
    print(f"\n{'detector':28s} {'cold [s]':>10s} {'warm [s]':>10s}  verdict on the first record")
    names = list(available_detectors())
    if "kalman" in names:
        names.insert(names.index("kalman") + 1, "kalman (filterpy baseline)")
    if args.only:
        keys = {"filterpy": "kalman (filterpy baseline)"}
        wanted = {keys.get(w, w) for w in args.only.split(",")}
        names = [n for n in names if n in wanted]
    for name in names:
        extra = ""
        if name == "classifier":
            spec = hard_conditions_spec(speeds=(100.0, 120.0, 140.0, 160.0), realisations=4,
                                        seed=8)
            train = [record_for(spec, i) for i in range(spec.n_records)]
            start = time.perf_counter()
            det = make_detector(name).fit(train)
            fit_s = time.perf_counter() - start
            extra = f"  (trained on {len(train)} records in {fit_s:.1f} s)"
            out["classifier_fit_seconds"] = fit_s
        elif name == "kalman (filterpy baseline)":
            try:
                det = make_detector("kalman", method="filterpy").fit(None)
            except (TypeError, ValueError) as exc:  # a detector without the baseline path
                print(f"{name:28s} not available ({exc})")
                continue
        else:
            det = make_detector(name).fit(None)
        repeats = args.baseline_repeats if "baseline" in name else args.repeats
        if name.startswith("kalman"):
            _clear_kalman_caches()
        cold, warm, verdicts = _timed(lambda k, d=det: d.detect([records[k]]), repeats)
        verdict = verdicts[0]
        print(f"{name:28s} {cold:10.3f} {warm:10.3f}  {verdict.damper} "
              f"({verdict.remaining_fraction:.2f} of c_b, fault score "
              f"{verdict.fault_score:.2f}){extra}")
        out["detectors"][name] = {"cold_s": cold, "warm_s": warm, "damper": verdict.damper,
                                  "remaining_fraction": verdict.remaining_fraction}

    fast, base = out["detectors"].get("kalman"), out["detectors"].get("kalman (filterpy baseline)")
    only = args.only.split(",") if args.only else []
    if not only or "before" in only or "kalman" in only:  # kalman: always beside main's
        runs: dict = {"before": [], "now": []}
        try:
            for _ in range(args.rounds):
                for key, rev in (("before", args.before), ("now", None)):
                    runs[key].append(_kalman_in_fresh_process(rev, 140.0, args.repeats + 1, 7))
        except (OSError, subprocess.CalledProcessError) as exc:
            print(f"kalman before ({args.before}) and now: not available ({exc})")
        else:
            print(f"\nkalman detector, each in a fresh process, same records, alternately "
                  f"{args.rounds} times:")
            figures = {}
            for key, label in (("before", f"before ({args.before})"), ("now", "now")):
                cold = statistics.median(r["cold_s"] for r in runs[key])
                warm = statistics.median(t for r in runs[key] for t in r["warm"])
                figures[key] = {"cold_s": cold, "warm_s": warm, "damper": runs[key][0]["damper"],
                                "remaining_fraction": runs[key][0]["remaining_fraction"]}
                if all("warm_cpu" in r for r in runs[key]):  # CPU time: less load-dependent
                    figures[key]["warm_cpu_s"] = statistics.median(
                        t for r in runs[key] for t in r["warm_cpu"])
                cpu = figures[key].get("warm_cpu_s")
                print(f"  {label:24s} {cold:10.3f} {warm:10.3f}  {runs[key][0]['damper']} "
                      f"({runs[key][0]['remaining_fraction']:.2f} of c_b)"
                      + ("" if cpu is None else f"  warm CPU {cpu:.3f} s"))
            b, n = figures["before"], figures["now"]
            out["kalman_before_now"] = {**figures, "speedup_warm": b["warm_s"] / n["warm_s"],
                                        "speedup_cold": b["cold_s"] / n["cold_s"],
                                        "before_revision": args.before}
            print(f"  speed-up: {b['warm_s'] / n['warm_s']:.2f}x warm, "
                  f"{b['cold_s'] / n['cold_s']:.2f}x cold"
                  + (f", {b['warm_cpu_s'] / n['warm_cpu_s']:.2f}x warm CPU time"
                     if "warm_cpu_s" in b and "warm_cpu_s" in n else ""))
    if not only or "fleet" in only:
        out["kalman_fleet"] = _fleet(args)
    if not only or "grid" in only:
        out["kalman_healthy_grid"] = _healthy_grid(records, args.grid_repeats)
    if fast and base:
        out["kalman_filterpy_ratio"] = {"cold": base["cold_s"] / fast["cold_s"],
                                        "warm": base["warm_s"] / fast["warm_s"]}
        print(f"kalman steady-state path vs its filterpy baseline, same run: "
              f"{base['warm_s'] / fast['warm_s']:.1f}x faster warm, "
              f"{base['cold_s'] / fast['cold_s']:.1f}x cold")
    cold, warm, est = _timed(lambda k: estimate_speed(records[k]), args.repeats)
    print(f"{'speed from the data':28s} {cold:10.3f} {warm:10.3f}  {est.speed_kmh:.1f} "
          f"+/- {est.uncertainty_kmh:.1f} km/h (true {rec.speed_kmh:g})")
    out["estimate_speed"] = {"cold_s": cold, "warm_s": warm, "speed_kmh": est.speed_kmh}

    # 2. The feature step against the pair-by-pair scipy baseline, at equal accuracy.
    f_ours, S_ours = cross_spectra(rec, POINTS)
    f_base, S_base = _csd_baseline(rec, POINTS)
    rel = float(np.max(np.abs(S_ours - S_base)) / np.max(np.abs(S_base)))
    if not (np.allclose(f_ours, f_base) and rel < 1e-10):
        raise SystemExit(f"cross-spectra differ from scipy.signal.csd (relative {rel:.1e})")
    _, t_ours, _ = _timed(lambda k: cross_spectra(records[k], POINTS), args.repeats)
    _, t_base, _ = _timed(lambda k: _csd_baseline(records[k], POINTS), args.repeats)
    features = RecordFeatures().fit()
    _, t_feat, _ = _timed(lambda k: features.transform([records[k]]), args.repeats)
    print(f"\ncross-spectral matrix of the 5 points (15 spectra), equal to scipy.signal.csd "
          f"within {rel:.1e}:")
    print(f"  one STFT, all pairs     {1e3 * t_ours:8.2f} ms")
    print(f"  scipy.signal.csd x 15   {1e3 * t_base:8.2f} ms   ratio {t_base / t_ours:.1f}x")
    print(f"all {features.n_features_out_} classifier features of a record: "
          f"{1e3 * t_feat:.2f} ms")
    out["cross_spectra"] = {"ours_s": t_ours, "scipy_csd_s": t_base, "ratio": t_base / t_ours,
                            "max_relative_difference": rel}
    out["features_s"] = t_feat
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
