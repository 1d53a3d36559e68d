"""The stress table of issue 8: every detector, one condition per row, on held-out seeds.

Each row changes one thing from a *reference* condition, the narrower hard
conditions the defaults were first calibrated on
(:data:`damperwatch.datasets.conditions.CALIBRATION_CONDITIONS`: Gaussian track,
sigma 1-2 mm, cross-level 0.2-1 mm, per-corner tolerances of 5 %, noise,
60-160 km/h, 2 km at 500 Hz) with the test bogie's parameters within 5 %:

=====================  ==================================================================
``mismatch 0 %``       the test bogie is the model's (tolerances and track still vary)
``mismatch 5 %``       the reference
``mismatch 10 %``      every Table 1 parameter within 10 %, J_w 30 %, geometry 1 %,
                       track under each wheel k_r or 2 k_r (the parameter part of item 1)
``no cross-level``     both rails alike
``speed error 3 %``    the speed handed to the detectors is off by up to +/-3 % (uniform)
``speed error 5 %``    ... by up to +/-5 %
``points B21,B22``     the reference records, detectors given the rear points only
                       (rms and classifier; the Kalman detector's two-point results
                       are the ten pairs below, B21,B22 among them)
``100 Hz``             sampled at 100 Hz
``500 m``, ``5 km``    records of 500 m, of 5 km
``widened``            the full item-1 set (``hard_conditions_spec``) over every
                       (fs, length) of ``WIDENED_FORMATS`` (100-1000 Hz, 500 m-5 km)
=====================  ==================================================================

Beyond the calibration (``--rows beyond``, :data:`BEYOND_ROWS`): the item-1 hard
conditions the per-point-set margins were set on (2 km at 500 Hz), with one
factor pushed past anything tuned on: every parameter within 15 % (J_w 45 %,
geometry 2 %), a speed given 5 % low or high or off by up to 6 %, speeds of
40-200 km/h, cross-level up to 2 mm, sigma 0.5-3.5 mm, per-corner tolerances of
10 %, sensor noise of 0.05 m/s^2 + 5 %, the paper's fixed-amplitude track
synthesis, 10 km at 100 Hz, 300 m at 1000 Hz, 500 m at 2000 Hz, and the rear points
B21,B22 alone (every detector, Kalman included), and records with no lead-in
(cut off at the analysis start, as a logger's CSV starts mid-run).
``beyond: hard`` is the base on the same seed.

Rows 1-11 use the same seed, so their records share tracks, speeds and
tolerance draws and differ only by the row's factor (a paired comparison);
``widened`` has a seed of its own.  Seeds are >= 1000 (never those the
detectors' defaults were tuned on).  Detectors: ``rms`` and ``kalman`` with no
training data (``fit(None)``), and ``classifier`` trained on a generated
hard-conditions training set of another seed (``--train-seed``, 2 km at 500 Hz;
one classifier per point set).  For every row and detector: right damper at
0 / 0.2 / 0.4 / 0.6 / 0.8 of c_b, false alarms on healthy records, severity MAE
given the true damper, each with the number of records behind it.  Also the
Kalman detector on all ten point pairs (``--pairs``; reference conditions,
``--pairs-n-healthy`` and ``--pairs-n-per-cell`` records; the rms detector's
default pair is B11,B12, so the reference row is its front pair).

Records are generated once into ``--cache`` (HDF5, keyed by their spec) and
reused by a later run (e.g. on another branch's detectors).

Usage::

    nice -n 10 python analysis/stress_table.py [--n-healthy 30] [--n-per-cell 2]
        [--seed 1000] [--rows all] [--detectors rms,kalman,classifier] [--pairs]
        [--jobs 2] [--figures docs/figures/evaluation] [-o analysis/output/stress.json]
    python analysis/stress_table.py --markdown analysis/output/stress.json [AFTER.json]
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import sys
import time
from pathlib import Path

from damperwatch.datasets.conditions import (
    CALIBRATION_CONDITIONS,
    HARD_CONDITIONS,
    condition_specs,
    hard_conditions_spec,
    widened_specs,
)
from damperwatch.datasets.spec import PERTURBABLE, Range
from damperwatch.simulators.dofs import POINTS

LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
REFERENCE = {**CALIBRATION_CONDITIONS, "parameter_perturbation": 0.05}
#: The parameter part of item 1: every parameter off the model, both track readings.
MISMATCH_10 = {
    **REFERENCE, "parameter_perturbation": 0.10, "perturbed": HARD_CONDITIONS["perturbed"],
    "perturbation_widths": HARD_CONDITIONS["perturbation_widths"],
    "track_factors": HARD_CONDITIONS["track_factors"]}
#: Row name -> (conditions, spec changes, points given to the detectors or None).
ROWS: dict[str, tuple[dict | None, dict, tuple[str, ...] | None]] = {
    "mismatch 0 %": (REFERENCE, {"parameter_perturbation": 0.0}, None),
    "mismatch 5 %": (REFERENCE, {}, None),
    "mismatch 10 %": (MISMATCH_10, {}, None),
    "no cross-level": (REFERENCE, {"cross_level": (0.0,)}, None),
    "speed error 3 %": (REFERENCE, {"speed_error": 0.03}, None),
    "speed error 5 %": (REFERENCE, {"speed_error": 0.05}, None),
    "points B21,B22": (REFERENCE, {}, ("B21", "B22")),
    "100 Hz": (REFERENCE, {"fs": 100.0}, None),
    "500 m": (REFERENCE, {"length": 500.0}, None),
    "5 km": (REFERENCE, {"length": 5000.0}, None),
    "widened": (None, {}, None),
    # The hard conditions' track does not repeat (n_components=None); the paper's
    # 300 lines repeat it every 920 m.
    "widened, 300-line track": (None, {"n_components": 300}, None),
    # The "four or five points": the same records with the centre point too.
    "widened, all five points": (None, {}, tuple(POINTS)),
}
#: Beyond the calibration: the item-1 hard conditions (what the margins were set on,
#: 2 km at 500 Hz here) with one factor pushed past anything the defaults were tuned
#: on.  ``beyond: hard`` is the base itself, on the same seed (a paired comparison).
_WIDTHS = HARD_CONDITIONS["perturbation_widths"]
#: A row's pseudo-change: the records' lead-in is cut off after generation.
CUT_LEAD_IN = "cut_lead_in"
BEYOND_ROWS: dict[str, tuple[dict | None, dict, tuple[str, ...] | None]] = {
    "beyond: hard": (HARD_CONDITIONS, {}, None),
    "beyond: mismatch 15 %": (HARD_CONDITIONS, {
        "parameter_perturbation": 0.15,
        "perturbation_widths": {**_WIDTHS, "J_w": 0.45, "a_b": 0.02, "b": 0.02, "e": 0.02}},
        None),
    "beyond: speed 5 % low": (HARD_CONDITIONS, {"speed_error": 0.0, "speed_bias": -0.05},
                              None),
    "beyond: speed 5 % high": (HARD_CONDITIONS, {"speed_error": 0.0, "speed_bias": 0.05},
                               None),
    "beyond: speed error 6 %": (HARD_CONDITIONS, {"speed_error": 0.06}, None),
    "beyond: speeds 40-200 km/h": (HARD_CONDITIONS, {"speeds": Range(40.0, 200.0)}, None),
    "beyond: cross-level 0-2 mm": (HARD_CONDITIONS, {"cross_level": Range(0.0, 2.0e-3)},
                                   None),
    "beyond: sigma 0.5-3.5 mm": (HARD_CONDITIONS, {"sigma": Range(0.5e-3, 3.5e-3)}, None),
    "beyond: tolerances 10 %": (HARD_CONDITIONS, {"damper_tolerance": 0.10,
                                                  "spring_tolerance": 0.10}, None),
    "beyond: noise 5 %": (HARD_CONDITIONS, {"noise_abs": 0.05, "noise_rel": 0.05}, None),
    "beyond: paper track synthesis": (HARD_CONDITIONS, {"synthesis": ("paper",)}, None),
    "beyond: 10 km at 100 Hz": (HARD_CONDITIONS, {"length": 10000.0, "fs": 100.0}, None),
    "beyond: 300 m at 1000 Hz": (HARD_CONDITIONS, {"length": 300.0, "fs": 1000.0}, None),
    "beyond: 500 m at 2000 Hz": (HARD_CONDITIONS, {"length": 500.0, "fs": 2000.0}, None),
    "beyond: points B21,B22": (HARD_CONDITIONS, {}, ("B21", "B22")),
    # The paper's 300 lines repeat the track every 920 m; a real line does not (the
    # hard conditions' own track does not either).
    "beyond: 300-line track": (HARD_CONDITIONS, {"n_components": 300}, None),
    "beyond: 10 km at 100 Hz, 300-line track": (
        HARD_CONDITIONS, {"length": 10000.0, "fs": 100.0, "n_components": 300}, None),
    # A logger's CSV starts with the bogie already running: the records' lead-in cut
    # off (analysis_start 0), as `score` reads a file with no '# analysis_start_s:'.
    "beyond: no lead-in": (HARD_CONDITIONS, {CUT_LEAD_IN: True}, None),
}
ROWS.update(BEYOND_ROWS)
assert set(PERTURBABLE) <= set(MISMATCH_10["perturbed"])


def row_specs(row: str, n_healthy: int, n_per_cell: int, seed: int):
    """The DatasetSpecs of one row (healthy, then faulty; several formats for ``widened``)."""
    base, changes, _ = ROWS[row]
    changes = {k: v for k, v in changes.items() if k != CUT_LEAD_IN}
    if base is None:
        return widened_specs(n_healthy, n_per_cell, seed + 1, levels=LEVELS, **changes)
    return condition_specs(n_healthy, n_per_cell, seed, base=base, levels=LEVELS, **changes)


#: The DatasetSpec fields when the cache began; later fields enter the key only when
#: they differ from their default, so a run on a newer branch finds the same records.
_KEY_FIELDS = (
    "corners", "levels", "healthy", "healthy_repeats", "combinations", "speeds", "sigma",
    "synthesis", "cross_level", "damper_tolerance", "spring_tolerance", "noise_abs",
    "noise_rel", "length", "fs", "realisations", "seed", "params", "parameter_perturbation",
    "perturbed", "paired", "channels", "n_components", "wavelength_min", "wavelength_max",
    "smoothing_length", "perturbation_widths", "track_factors", "cross_level_zero_share",
    "speed_error", "speed_bias")


def _cache_key(spec) -> str:
    from damperwatch.datasets.spec import DatasetSpec

    settings, defaults = spec.to_dict(), DatasetSpec().to_dict()
    settings = {k: v for k, v in settings.items()
                if k in _KEY_FIELDS or v != defaults.get(k)}
    if "params" in settings:  # parameters added later, at their defaults, change nothing
        nominal = defaults["params"]
        settings["params"] = {k: v for k, v in settings["params"].items()
                              if k in _PARAM_FIELDS or v != nominal.get(k)}
    return hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]


_PARAM_FIELDS = ("m_b", "m_w", "m_r", "a_b", "b", "e", "J_btheta", "J_bphi", "J_w", "k_b",
                 "c_b", "k_r", "c_r", "k_H", "track_factor")


def _cached(spec, cache: Path, jobs: int) -> Path:
    from damperwatch.datasets.generate import generate

    key = _cache_key(spec)
    path = cache / f"{key}.h5"
    cache.mkdir(parents=True, exist_ok=True)
    if not path.exists() or not _complete(path):
        generate(spec, path, n_jobs=jobs, progress=False)  # resumes an interrupted file
    return path


def _complete(path: Path) -> bool:
    import h5py

    with h5py.File(path, "r") as f:
        return bool(f.attrs.get("complete", 0))


def load_records(specs, cache: Path, jobs: int) -> list:
    """Every record of ``specs``, generated into ``cache`` unless already there."""
    from damperwatch.datasets.store import open_dataset

    out = []
    for spec in specs:
        with open_dataset(_cached(spec, cache, jobs)) as ds:
            out += list(ds.records())
    return out


def cut_lead_in(record):
    """The record from its analysis start on, as a logger would have written it
    (``analysis_start`` 0; labels kept)."""
    import dataclasses

    start = math.ceil(record.analysis_start * record.fs - 1e-9)
    trace = None if record.speed_trace is None else record.speed_trace[start:]
    return dataclasses.replace(record, accelerations=record.accelerations[:, start:],
                               analysis_start=0.0, speed_trace=trace)


def probe_records(n_healthy: int, n_faulty: int, cache: str, max_level: float = 0.4,
                  row: str = "beyond: hard", seed: int = 2400) -> tuple[list, list]:
    """The first ``n_healthy`` healthy records and ``n_faulty`` faulty ones (at most
    ``max_level`` of c_b) of a stress row as this table generates it (100 healthy and 3
    per damper and level; the probes of ``analysis/kalman_*.py`` score these)."""
    specs = row_specs(row, 100, 3, seed)
    healthy = load_records(specs[:1], Path(cache), 1)[:n_healthy]
    faulty = load_records(specs[1:], Path(cache), 1)
    return healthy, [r for r in faulty if r.metadata["labels"]["level"] <= max_level][:n_faulty]


def probe_parser(doc: str, output: str) -> argparse.ArgumentParser:
    """The options of a probe on :func:`probe_records` (``--n-healthy``, ``--n-faulty``,
    ``--cache``, ``-o``)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=12)
    ap.add_argument("--n-faulty", type=int, default=8)
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("-o", "--output", default=output)
    return ap


def save_probe(out: dict, path: str, summary: dict) -> int:
    """Write a probe's ``out`` as JSON to ``path`` and print its ``summary``; 0 (exit code)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0


def _cell(metric: dict | None) -> dict:
    return {"value": None, "n": 0} if metric is None else metric


def summarise(metrics: dict) -> dict:
    """The table's cells from one detector's :func:`~damperwatch.detectors.evaluation.evaluate`
    metrics (all records, whatever their speed)."""
    levels = {f"{lv:.1f}": _cell(metrics["isolation_by_level"].get(f"{lv:.1f}"))
              for lv in LEVELS}
    n_h = metrics["n_healthy"]
    far = metrics["false_alarm_rate"]
    mae_n = sum(v["n"] for v in metrics["severity_mae_by_level"].values())
    return {"right_damper_by_level": levels,
            "false_alarms": {"value": far, "n": n_h,
                             "k": None if far is None else round(far * n_h)},
            "severity_mae": {"value": metrics["severity_mae"], "n": mae_n},
            "seconds_per_record": metrics["seconds_per_record"]}


#: Shortest analysed duration [s] the classifier's features take (two 4 s Welch segments).
CLASSIFIER_MIN_S = 8.0


def _scorable(name: str, records: list) -> list:
    """The records ``name`` can score: the classifier needs 8 s after the lead-in."""
    if name != "classifier":
        return records
    return [r for r in records if r.duration - r.analysis_start >= CLASSIFIER_MIN_S]


def _detectors(names, points, classifiers):
    from damperwatch.detectors.registry import make_detector

    out = {}
    for name in names:
        if name == "classifier":
            out[name] = classifiers[points or "default"]
        else:
            kwargs = {} if points is None else {"points": points}
            out[name] = make_detector(name, **kwargs).fit(None)
    return out


def _train_classifiers(args, points_sets, cache):
    from damperwatch.detectors.registry import make_detector

    spec = hard_conditions_spec(realisations=args.train_realisations, seed=args.train_seed)
    records = load_records([spec], cache, args.jobs)
    out, info = {}, {"n_records": len(records), "seed": args.train_seed,
                     "spec": spec.summary()}
    for points in points_sets:
        kwargs = {} if points == "default" else {"points": points}
        start = time.perf_counter()
        out[points] = make_detector("classifier", random_state=0, **kwargs).fit(records)
        info[",".join(points) if points != "default" else "default"] = {
            "fit_seconds": time.perf_counter() - start}
    return out, info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=30, help="healthy records per row")
    ap.add_argument("--n-per-cell", type=int, default=2,
                    help="records per damper and level per row (x4 dampers per level)")
    ap.add_argument("--seed", type=int, default=1000, help="held-out seed (>= 1000)")
    ap.add_argument("--levels", default=None,
                    help="damper levels of the faulty records, comma-separated fractions of "
                         "c_b (default 0,0.2,0.4,0.6,0.8); also the levels --markdown shows")
    ap.add_argument("--rows", default="all",
                    help="row names separated by ';', all, reference (the one-factor rows "
                         "and widened), beyond, or none (e.g. pairs only)")
    ap.add_argument("--detectors", default="rms,kalman,classifier")
    ap.add_argument("--train-realisations", type=int, default=16,
                    help="classifier training set: 25 records per realisation")
    ap.add_argument("--train-seed", type=int, default=2000)
    ap.add_argument("--pairs", action="store_true", help="also kalman on all ten point pairs")
    ap.add_argument("--pairs-n-healthy", type=int, default=30)
    ap.add_argument("--pairs-n-per-cell", type=int, default=1)
    ap.add_argument("--pairs-row", default="mismatch 5 %",
                    help="the row whose conditions the pairs are scored on")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--figures", help="write the evaluation figures of the 'widened' row here")
    ap.add_argument("--filter-run-in", type=float, default=None, metavar="S",
                    help="set kalman.FILTER_RUN_IN_S (0: the Kalman detector before it, "
                         "scoring the filters' start-up where a record has no lead-in)")
    ap.add_argument("--label", default="", help="what was measured (branch, commit)")
    ap.add_argument("--resume", action="store_true",
                    help="keep the rows (and pairs) already in --output; run the others")
    ap.add_argument("-o", "--output", default="analysis/output/stress.json")
    ap.add_argument("--markdown", nargs="+", metavar="JSON",
                    help="print the markdown table of one run (or before/after of two) and exit")
    ap.add_argument("--plot", nargs=2, metavar=("PNG", "LABEL=JSON[,LABEL=JSON]"),
                    help="draw the false alarms of the runs' rows with 95 %% intervals and "
                         "exit")
    args = ap.parse_args(argv)
    global LEVELS
    if args.levels:
        LEVELS = tuple(sorted(float(v) for v in args.levels.split(",")))
    if args.markdown:
        print(markdown([json.loads(Path(p).read_text()) for p in args.markdown]))
        return 0
    if args.plot:
        png, spec = args.plot
        runs = {lab: json.loads(Path(f).read_text())
                for lab, f in (item.split("=", 1) for item in spec.split(","))}
        plot_false_alarms(runs, png)
        return 0
    if args.seed < 1000:
        print("stress_table: --seed must be >= 1000 (held out from tuning)", file=sys.stderr)
        return 2
    rows = (list(ROWS) if args.rows == "all" else [] if args.rows == "none"
            else list(BEYOND_ROWS) if args.rows == "beyond"
            else [r for r in ROWS if r not in BEYOND_ROWS] if args.rows == "reference"
            else [r.strip() for r in args.rows.split(";")])
    bad = [r for r in rows if r not in ROWS]
    if bad:
        print(f"stress_table: unknown rows {bad}; choose among {list(ROWS)}", file=sys.stderr)
        return 2
    names = args.detectors.split(",")
    cache = Path(args.cache)
    if args.filter_run_in is not None:
        import damperwatch.detectors.kalman as kalman

        kalman.FILTER_RUN_IN_S = args.filter_run_in

    from damperwatch.detectors.evaluation import evaluate, write_evaluation

    out = {"label": args.label, "seed": args.seed, "levels": list(LEVELS),
           "n_healthy": args.n_healthy,
           "n_per_cell": args.n_per_cell, "rows": {}, "started": time.strftime("%H:%M:%S")}
    if args.resume and Path(args.output).exists():
        out = json.loads(Path(args.output).read_text())
        out.setdefault("resumed", []).append(
            {"at": time.strftime("%H:%M:%S"), "n_healthy": args.n_healthy,
             "n_per_cell": args.n_per_cell})
        rows = [r for r in rows if r not in out["rows"]]
    classifiers = {}
    if "classifier" in names and rows:
        sets = {"default"} | {ROWS[r][2] for r in rows if ROWS[r][2] is not None}
        t0 = time.perf_counter()
        classifiers, out["classifier_training"] = _train_classifiers(args, sorted(sets, key=str),
                                                                     cache)
        print(f"classifiers trained ({time.perf_counter() - t0:.0f} s)", flush=True)
    for row in rows:
        t0 = time.perf_counter()
        specs = row_specs(row, args.n_healthy, args.n_per_cell, args.seed)
        records = load_records(specs, cache, args.jobs)
        if ROWS[row][1].get(CUT_LEAD_IN):
            records = [cut_lead_in(r) for r in records]
        t_gen = time.perf_counter() - t0
        points = ROWS[row][2]
        # Two points on the reference: the Kalman detector's results are the ten pairs
        # (--pairs); beyond the calibration it is scored on its own row.
        # The reference B21,B22 row's Kalman figures are the pairs' (--pairs).
        dets = _detectors([n for n in names if points is None or n != "kalman"
                           or row in BEYOND_ROWS or len(points) > 2], points, classifiers)
        batch = max(4, math.ceil(len(records) / (4 * args.jobs)))
        res, errors, excluded = None, {}, {}
        for name, det in dets.items():
            usable = _scorable(name, records)
            if len(usable) < len(records):
                excluded[name] = len(records) - len(usable)
            try:
                one = evaluate({name: det}, usable, n_jobs=args.jobs, batch_size=batch)
            except Exception as exc:  # a detector that cannot score this row: say why
                errors[name] = f"{type(exc).__name__}: {exc}"
                continue
            if res is None:
                res = one
            else:
                res["detectors"].update(one["detectors"])
        out["rows"][row] = {"n_records": len(records), "points": points,
                            "specs": [s.summary() for s in specs], "errors": errors,
                            "excluded": excluded,
                            "detectors": {n: summarise(m) for n, m in res["detectors"].items()}
                            if res else {},
                            "seconds": time.perf_counter() - t0, "generate_seconds": t_gen}
        if row == "widened" and args.figures and res:
            write_evaluation(res, args.figures)
        print(f"{row}: {len(records)} records, {time.perf_counter() - t0:.0f} s", flush=True)
        print(markdown([{"rows": {row: out["rows"][row]}}]), flush=True)
        _write(out, args.output)
    if args.pairs:
        specs = row_specs(args.pairs_row, args.pairs_n_healthy, args.pairs_n_per_cell,
                          args.seed)
        records = load_records(specs, cache, args.jobs)
        out.setdefault("pairs", {})
        out["pairs_row"] = args.pairs_row
        # The rear and the front pair first (issue 8's two-point targets), then the rest.
        first = [("B21", "B22"), ("B11", "B12")]
        order = first + [p for p in itertools.combinations(POINTS, 2) if p not in first]
        for pair in order:
            if ",".join(pair) in out["pairs"]:
                continue
            t0 = time.perf_counter()
            dets = _detectors(["kalman"], pair, classifiers)
            batch = max(4, math.ceil(len(records) / (4 * args.jobs)))
            res = evaluate(dets, records, n_jobs=args.jobs, batch_size=batch)
            out["pairs"][",".join(pair)] = summarise(res["detectors"]["kalman"])
            print(f"pair {pair}: {time.perf_counter() - t0:.0f} s", flush=True)
            _write(out, args.output)
        print(pairs_markdown([out]))
    out["finished"] = time.strftime("%H:%M:%S")
    _write(out, args.output)
    return 0


def _write(out: dict, path: str) -> None:
    """Write ``out``, merging its rows and pairs into what the file holds (two runs of
    the script may add rows and pairs to one file at the same time)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.exists():
        on_disk = json.loads(target.read_text())
        for key in ("rows", "pairs"):
            if key in on_disk or key in out:
                out[key] = {**on_disk.get(key, {}), **out.get(key, {})}
    tmp = target.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    tmp.replace(target)


def right_by_level(counts: list) -> str:
    """``"a / b / ... (n)"`` from (right, records) per level: percentages, "-" for none,
    and the records of the first level."""
    pct = " / ".join(str(round(100 * k / n)) if n else "-" for k, n in counts)
    return f"{pct} ({counts[0][1]})"


def _pct(cell: dict) -> str:
    return "-" if cell["value"] is None else f"{100 * cell['value']:.0f}"


def _cells(res: dict) -> tuple[str, str, str, str]:
    levels = res["right_damper_by_level"]
    right = " / ".join(_pct(levels[f"{lv:.1f}"]) for lv in LEVELS)
    n_level = sorted({levels[f"{lv:.1f}"]["n"] for lv in LEVELS})
    fa = res["false_alarms"]
    fa_text = "-" if fa["value"] is None else f"**{100 * fa['value']:.1f}**" \
        if fa["value"] > 0.01 else f"{100 * fa['value']:.1f}"
    mae = res["severity_mae"]["value"]
    return (right + f" ({'/'.join(map(str, n_level))})",
            f"{fa_text} ({fa['k']}/{fa['n']})", "-" if mae is None else f"{mae:.3f}",
            f"{1e3 * res['seconds_per_record']:.0f}")


def markdown(runs: list[dict]) -> str:
    """Markdown table of one run, or of two (before / after) side by side per detector."""
    head = ("| condition | detector | right damper % at 0 / 0.2 / 0.4 / 0.6 / 0.8 of c_b "
            "(records per level) | false alarms % (k/n healthy) | severity MAE |")
    if len(runs) == 2:
        head = ("| condition | detector | right damper %, before | after "
                "| false alarms %, before | after | severity MAE, before | after |")
    lines = [head, "|" + " --- |" * (head.count("|") - 1)]
    rows = [r for r in ROWS if any(r in run["rows"] for run in runs)]
    for row in rows:
        names = [n for n in ("rms", "kalman", "classifier")
                 if any(n in run["rows"].get(row, {}).get("detectors", {}) for run in runs)]
        for name in names:
            cells = [_cells(r["rows"][row]["detectors"][name])
                     if row in r["rows"] and name in r["rows"][row]["detectors"]
                     else ("-", "-", "-", "-") for r in runs]
            if len(runs) == 1:
                lines.append(f"| {row} | {name} | {cells[0][0]} | {cells[0][1]} | "
                             f"{cells[0][2]} |")
            else:
                lines.append(f"| {row} | {name} | {cells[0][0]} | {cells[1][0]} | "
                             f"{cells[0][1]} | {cells[1][1]} | {cells[0][2]} | {cells[1][2]} |")
    return "\n".join(lines)


def plot_false_alarms(runs: dict[str, dict], path: str, rows: list[str] | None = None,
                      target: float = 0.01) -> None:
    """False alarms per row and detector with exact (Clopper-Pearson) 95 % intervals.

    Parameters
    ----------
    runs : dict of str to dict
        Legend label -> one run of this script (JSON); every detector of each run is drawn.
    path : str
        PNG file to write.
    rows : list of str, optional
        Rows to draw, in order (default every row of the first run).
    target : float
        The issue's false-alarm target, drawn as a line.
    """
    import numpy as np
    from scipy.stats import binomtest

    from damperwatch.figures import pyplot, save_png

    rows = rows or list(next(iter(runs.values()))["rows"])
    series = [(f"{label}: {name}", run, name) for label, run in runs.items()
              for name in ("rms", "kalman", "classifier")
              if any(name in run["rows"].get(r, {}).get("detectors", {}) for r in rows)]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8.0, 0.2 * len(rows) * len(series) + 1.5))
    height = 0.8 / len(series)
    y0 = np.arange(len(rows))
    for k, (label, run, name) in enumerate(series):
        rate, lo, hi = [], [], []
        for row in rows:
            fa = run["rows"].get(row, {}).get("detectors", {}).get(name, {}).get(
                "false_alarms", {"k": None})
            if fa["k"] is None or not fa["n"]:  # not scored: no bar
                rate.append(np.nan)
                lo.append(0.0)
                hi.append(0.0)
                continue
            ci = binomtest(fa["k"], fa["n"]).proportion_ci(0.95)
            rate.append(100 * fa["k"] / fa["n"])
            lo.append(rate[-1] - 100 * ci.low)
            hi.append(100 * ci.high - rate[-1])
        ax.barh(y0 + (k - (len(series) - 1) / 2) * height, rate, height, xerr=[lo, hi],
                label=label, capsize=2)
    ax.axvline(100 * target, color="k", lw=1, ls="--", label=f"target {100 * target:g} %")
    ax.set_yticks(y0, [r.replace("beyond: ", "") for r in rows])
    ax.invert_yaxis()
    ax.set_xlabel("healthy records called failed [%] (bars: 95 % exact binomial interval)")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    save_png(fig, path)


def pairs_markdown(runs: list[dict]) -> str:
    """Markdown table of the kalman detector on the ten point pairs (before / after)."""
    cols = " | ".join(f"right damper % 0 / 0.2 / 0.4 / 0.6 / 0.8, {lab} | false alarms, {lab}"
                      for lab in (["before", "after"] if len(runs) == 2 else ["kalman"]))
    lines = [f"| points | {cols} |", "|" + " --- |" * (1 + 2 * len(runs))]
    pairs = [",".join(p) for p in itertools.combinations(POINTS, 2)]
    for pair in [p for p in pairs if any(p in r.get("pairs", {}) for r in runs)]:
        cells = []
        for r in runs:
            c = _cells(r["pairs"][pair]) if pair in r.get("pairs", {}) else ("-",) * 4
            cells += [c[0], c[1]]
        lines.append(f"| {pair} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
