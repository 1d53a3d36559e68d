"""How the model-based detectors do on hard-condition records, per severity level.

Records: Gaussian synthesis, vertical sigma drawn in [1.0, 2.5] mm (unknown to
the detectors), cross-level sigma in [0.5, 1.0] mm, every healthy spring and
damper off nominal by a uniform +/-5 % (per corner), white sensor noise,
speeds uniform in 60-160 km/h, 2 km at 500 Hz.  The failed damper keeps
``level`` of the nominal c_b.

With ``--mismatch 0.05`` the test bogie also differs from the detectors' model:
each of ``MISMATCHED`` (masses, inertias, k_b, c_b, track and contact) is drawn
per record within +/-5 %.  Detectors named ``NAME+cal`` are fitted on
``--n-calibration`` healthy records drawn the same way from another seed
(``--seed + 1``): a calibration on healthy runs, never on the evaluation
records.

Usage::

    python analysis/hard_conditions.py [--n-healthy 200] [--n-per-cell 10] [--seed 0]
        [--mismatch 0.05] [--n-calibration 200] [--detectors rms,kalman,rms+cal,kalman+cal]
        [--jobs 2] [-o analysis/output/hard_conditions.json]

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

from damperwatch.records import Record
from damperwatch.simulators import CORNERS, BogieParameters, DamperState, TrackSettings, simulate

LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
SENSOR_NOISE = 0.03  # m/s^2, white, per channel


#: Bogie parameters of the test bogie drawn off the detector's model (``--mismatch``).
MISMATCHED = ("m_b", "J_btheta", "J_bphi", "m_w", "k_b", "c_b", "k_r", "c_r", "k_H")


def test_bogie(seed: int, mismatch: float) -> BogieParameters:
    """Table 1 with each of ``MISMATCHED`` scaled by a uniform factor in 1 +/- ``mismatch``.

    Drawn from its own stream (``[seed, 1]``), so a record's track, speed and
    tolerances do not depend on ``mismatch``.
    """
    nominal = BogieParameters()
    if mismatch == 0:
        return nominal
    rng = np.random.default_rng([seed, 1])
    return nominal.with_changes(**{
        name: getattr(nominal, name) * float(rng.uniform(1 - mismatch, 1 + mismatch))
        for name in MISMATCHED})


def hard_record(label: str, level: float, seed: int, length: float = 2000.0,
                fs: float = 500.0, mismatch: float = 0.0) -> Record:
    """One record under the hard conditions (all random choices from ``seed``).

    ``mismatch`` > 0 also draws the test bogie's parameters off the model
    (:func:`test_bogie`); ``level`` is a fraction of the test bogie's own c_b.
    """
    rng = np.random.default_rng(seed)
    speed = float(rng.uniform(60.0, 160.0))
    sigma = float(rng.uniform(1.0e-3, 2.5e-3))
    cross = float(rng.uniform(0.5e-3, 1.0e-3))
    damping = {c: float(rng.uniform(0.95, 1.05)) for c in CORNERS}
    stiffness = {c: float(rng.uniform(0.95, 1.05)) for c in CORNERS}
    if label != "none":
        damping[label] = level
    state = DamperState(damping, stiffness, allow_above_one=True)
    track = TrackSettings(length=length, sigma=sigma, synthesis="gaussian",
                          cross_level_sigma=cross)
    params = test_bogie(seed, mismatch)
    rec = simulate(speed, state, params, track=track, seed=int(rng.integers(2**31)), fs=fs)
    noisy = rec.accelerations + SENSOR_NOISE * rng.standard_normal(rec.accelerations.shape)
    meta = dict(rec.metadata, label=label, level=level, sigma=sigma, cross_level_sigma=cross,
                params=params.to_dict())
    return Record(noisy, rec.fs, rec.channels, rec.speed_kmh, rec.analysis_start, meta)


def make_set(n_healthy: int, n_per_cell: int, seed: int, mismatch: float = 0.0
             ) -> list[Record]:
    """Healthy records, then each damper at each level."""
    seeds = np.random.SeedSequence(seed).generate_state(n_healthy + 4 * len(LEVELS) * n_per_cell)
    jobs = [("none", 1.0)] * n_healthy + [
        (c, lv) for lv in LEVELS for c in CORNERS for _ in range(n_per_cell)]
    return [hard_record(lab, lv, int(s), mismatch=mismatch) for (lab, lv), s in zip(jobs, seeds)]


def summarise(records: list[Record], labels: np.ndarray, remaining: np.ndarray) -> dict:
    truth = np.array([r.metadata["label"] for r in records])
    level = np.array([r.metadata["level"] for r in records])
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
    ap.add_argument("--mismatch", type=float, default=0.0,
                    help="test bogie's parameters drawn within +/- this fraction (0.05)")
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
    records = make_set(args.n_healthy, args.n_per_cell, args.seed, args.mismatch)
    print(f"{len(records)} records (mismatch {args.mismatch:g}) in "
          f"{time.perf_counter() - t0:.1f} s")
    names = args.detectors.split(",")
    calibration = []
    if any(n.endswith("+cal") for n in names):
        cal_seed = args.seed + 1 if args.calibration_seed is None else args.calibration_seed
        calibration = make_set(args.n_calibration, 0, cal_seed, args.mismatch)
        print(f"{len(calibration)} healthy calibration records, seed {cal_seed}")
    makers = {"rms": RMSDetector, "kalman": KalmanDetector,
              "kalman-2pt": lambda: KalmanDetector(points=RMSDetector().points)}
    results = {}
    truth = [r.metadata["label"] for r in records]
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
                               "sensor_noise": SENSOR_NOISE, "truth": truth,
                               "levels": [r.metadata["level"] for r in records],
                               "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
