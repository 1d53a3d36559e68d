"""How the model-based detectors do on hard-condition records, per severity level.

Records: the one definition of the hard conditions,
:func:`damperwatch.datasets.conditions.hard_conditions_spec` (every parameter
off the model, both track readings, per-corner tolerances, cross-level from
none to 1 mm, noise, a speed known to +/-3 %), or with ``--conditions
calibration`` the narrower set the defaults were first calibrated on.  Records
are made by :func:`damperwatch.datasets.generate.record_for` from
:func:`~damperwatch.datasets.conditions.condition_specs`, so the same seed gives
the same records as ``damperwatch generate`` would.  The failed damper keeps
``level`` of the test bogie's own c_b.

``--mismatch`` overrides the relative perturbation of the test bogie's
parameters (``parameter_perturbation``; per-parameter widths such as J_w's
stay).  Detectors named ``NAME+cal`` are fitted on ``--n-calibration`` healthy
records drawn the same way from another seed (``--seed + 1``): a calibration on
healthy runs, never on the evaluation records.

Usage::

    python analysis/hard_conditions.py [--n-healthy 200] [--n-per-cell 10] [--seed 0]
        [--conditions hard|calibration] [--mismatch 0.05] [--n-calibration 200]
        [--detectors rms,kalman,rms+cal,kalman+cal] [--jobs 2]
        [-o analysis/output/hard_conditions.json]

Prints isolation accuracy per level, the false-alarm rate on healthy records and
the severity mean absolute error, and writes them as JSON (with every record's
fault score and verdict).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from damperwatch.datasets.conditions import (
    CALIBRATION_CONDITIONS,
    HARD_CONDITIONS,
    condition_specs,
)
from damperwatch.datasets.generate import record_for
from damperwatch.records import Record

LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
#: The conditions ``--conditions`` chooses from.
CONDITIONS = {"hard": HARD_CONDITIONS, "calibration": CALIBRATION_CONDITIONS}


def _records(spec, indices) -> list[Record]:
    return [record_for(spec, int(i)) for i in indices]


def make_set(n_healthy: int, n_per_cell: int, seed: int, mismatch: float | None = None,
             conditions: str = "hard", n_jobs: int = 1, **changes) -> list[Record]:
    """Healthy records, then each damper at each of ``LEVELS`` (``n_per_cell`` each).

    ``mismatch`` (if given) replaces ``parameter_perturbation``; ``changes`` are
    further ``DatasetSpec`` fields.  Record ``k`` of the result depends on
    ``(seed, k)`` only, whatever ``n_jobs``.
    """
    if mismatch is not None:
        changes["parameter_perturbation"] = mismatch
    specs = condition_specs(n_healthy, n_per_cell, seed, base=CONDITIONS[conditions],
                            levels=LEVELS, **changes)
    jobs = [(s, idx) for s in specs for idx in np.array_split(np.arange(s.n_records),
                                                              max(1, n_jobs))]
    if n_jobs == 1:
        return [r for s, idx in jobs for r in _records(s, idx)]
    from joblib import Parallel, delayed

    parts = Parallel(n_jobs=n_jobs)(delayed(_records)(s, idx) for s, idx in jobs)
    return [r for part in parts for r in part]


def truth_of(records: list[Record]) -> tuple[np.ndarray, np.ndarray]:
    """True damper label and remaining fraction of each record (from its labels)."""
    labels = [r.metadata["labels"] for r in records]
    return (np.array([lab["failed"] for lab in labels]),
            np.array([lab["level"] for lab in labels]))


def summarise(records: list[Record], labels: np.ndarray, remaining: np.ndarray) -> dict:
    truth, level = truth_of(records)
    out = {"false_alarm_rate": float(np.mean(labels[truth == "none"] != "none")),
           "n_healthy": int(np.sum(truth == "none")), "levels": {}}
    faulty = truth != "none"
    for lv in LEVELS:
        sel = faulty & np.isclose(level, lv)
        if not sel.any():
            continue
        ok = labels[sel] == truth[sel]
        out["levels"][f"{lv:.1f}"] = {
            "n": int(sel.sum()),
            "isolation_accuracy": float(ok.mean()),
            "missed": float(np.mean(labels[sel] == "none")),
            "severity_mae_when_isolated": float(np.mean(np.abs(remaining[sel][ok] - lv)))
            if ok.any() else None,
        }
    right = faulty & (labels == truth)
    out["severity_mae"] = (float(np.mean(np.abs(remaining[right] - level[right])))
                           if right.any() else None)
    return out


def _score(det, records: list[Record], n_jobs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Labels, remaining fractions and fault scores, records split over ``n_jobs`` workers."""
    from joblib import Parallel, delayed

    def run(chunk):
        labels = det.predict(chunk)
        return labels, det.remaining_fraction(chunk, labels), det.fault_score(chunk)

    chunks = [records[i::n_jobs] for i in range(n_jobs)]
    parts = Parallel(n_jobs=n_jobs)(delayed(run)(c) for c in chunks)
    order = np.argsort(np.concatenate([np.arange(len(records))[i::n_jobs]
                                       for i in range(n_jobs)]))
    return tuple(np.concatenate([p[k] for p in parts])[order] for k in range(3))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=200)
    ap.add_argument("--n-per-cell", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--conditions", choices=sorted(CONDITIONS), default="hard")
    ap.add_argument("--mismatch", type=float, default=None,
                    help="test bogie's parameters drawn within +/- this fraction "
                         "(default: the conditions' own)")
    ap.add_argument("--n-calibration", type=int, default=200,
                    help="healthy records (seed --calibration-seed) for the '+cal' detectors")
    ap.add_argument("--calibration-seed", type=int, default=None,
                    help="seed of the calibration records (default --seed + 1)")
    ap.add_argument("--detectors", default="rms,kalman,rms+cal,kalman+cal")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("-o", "--output", default="analysis/output/hard_conditions.json")
    args = ap.parse_args(argv)

    from damperwatch.detectors.kalman import KalmanDetector
    from damperwatch.detectors.rms import RMSDetector

    t0 = time.perf_counter()
    records = make_set(args.n_healthy, args.n_per_cell, args.seed, args.mismatch,
                       args.conditions, n_jobs=args.jobs)
    print(f"{len(records)} records ({args.conditions}, mismatch {args.mismatch}) in "
          f"{time.perf_counter() - t0:.1f} s")
    names = args.detectors.split(",")
    calibration = []
    if any(n.endswith("+cal") for n in names):
        cal_seed = args.seed + 1 if args.calibration_seed is None else args.calibration_seed
        calibration = make_set(args.n_calibration, 0, cal_seed, args.mismatch,
                               args.conditions, n_jobs=args.jobs)
        print(f"{len(calibration)} healthy calibration records, seed {cal_seed}")
    makers = {"rms": RMSDetector, "kalman": KalmanDetector,
              "kalman-2pt": lambda: KalmanDetector(points=RMSDetector().points)}
    results = {}
    truth = truth_of(records)[0].tolist()
    for name in names:
        base, _, cal = name.partition("+")
        t0 = time.perf_counter()
        det = makers[base]().fit(calibration if cal else None)
        fit_seconds = time.perf_counter() - t0
        t0 = time.perf_counter()
        labels, remaining, fault = _score(det, records, args.jobs)
        elapsed = time.perf_counter() - t0
        res = summarise(records, labels, remaining)
        res.update(seconds=elapsed, fit_seconds=fit_seconds,
                   params={k: repr(v) for k, v in det.get_params().items()},
                   learned={k: (v.tolist() if isinstance(v, np.ndarray) else v)
                            for k, v in vars(det).items()
                            if k.endswith("_") and not k.startswith("_")
                            and k in ("margin_", "decision_offset_", "n_training_records_",
                                      "scatter_scale_")},
                   fault_score=fault.tolist(), predicted=labels.tolist())
        results[name] = res
        mae = "-" if res["severity_mae"] is None else f"{res['severity_mae']:.3f}"
        print(f"\n{name}: {elapsed:.1f} s (fit {fit_seconds:.1f} s); false alarms "
              f"{res['false_alarm_rate']:.3f} on {res['n_healthy']} healthy; severity MAE "
              f"{mae}; learned {res['learned']}")
        for lv, r in res["levels"].items():
            print(f"  level {lv}: right damper {r['isolation_accuracy']:.3f}, "
                  f"missed {r['missed']:.3f} (n={r['n']})")
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"seed": args.seed, "mismatch": args.mismatch,
                               "conditions": args.conditions, "truth": truth,
                               "levels": truth_of(records)[1].tolist(),
                               "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
