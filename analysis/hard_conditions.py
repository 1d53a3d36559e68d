"""How the model-based detectors do on hard-condition records, per severity level.

Records: Gaussian synthesis, vertical sigma drawn in [1.0, 2.5] mm (unknown to
the detectors), cross-level sigma in [0.5, 1.0] mm, every healthy spring and
damper off nominal by a uniform +/-5 % (per corner), white sensor noise,
speeds uniform in 60-160 km/h, 2 km at 500 Hz.  The failed damper keeps
``level`` of the nominal c_b.

Usage::

    python analysis/hard_conditions.py [--n-healthy 200] [--n-per-cell 10] [--seed 0]
        [--detectors rms,kalman] [-o analysis/output/hard_conditions.json]

Prints isolation accuracy per level, the false-alarm rate on healthy records and
the severity mean absolute error, and writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from damperwatch.records import Record
from damperwatch.simulators import CORNERS, DamperState, TrackSettings, simulate

LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
SENSOR_NOISE = 0.03  # m/s^2, white, per channel


def hard_record(label: str, level: float, seed: int, length: float = 2000.0,
                fs: float = 500.0) -> Record:
    """One record under the hard conditions (all random choices from ``seed``)."""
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
    rec = simulate(speed, state, track=track, seed=int(rng.integers(2**31)), fs=fs)
    noisy = rec.accelerations + SENSOR_NOISE * rng.standard_normal(rec.accelerations.shape)
    meta = dict(rec.metadata, label=label, level=level, sigma=sigma, cross_level_sigma=cross)
    return Record(noisy, rec.fs, rec.channels, rec.speed_kmh, rec.analysis_start, meta)


def make_set(n_healthy: int, n_per_cell: int, seed: int) -> list[Record]:
    """Healthy records, then each damper at each level."""
    seeds = np.random.SeedSequence(seed).generate_state(n_healthy + 4 * len(LEVELS) * n_per_cell)
    jobs = [("none", 1.0)] * n_healthy + [
        (c, lv) for lv in LEVELS for c in CORNERS for _ in range(n_per_cell)]
    return [hard_record(lab, lv, int(s)) for (lab, lv), s in zip(jobs, seeds)]


def summarise(records: list[Record], labels: np.ndarray, remaining: np.ndarray) -> dict:
    truth = np.array([r.metadata["label"] for r in records])
    level = np.array([r.metadata["level"] for r in records])
    out = {"false_alarm_rate": float(np.mean(labels[truth == "none"] != "none")),
           "n_healthy": int(np.sum(truth == "none")), "levels": {}}
    faulty = truth != "none"
    for lv in LEVELS:
        sel = faulty & np.isclose(level, lv)
        ok = labels[sel] == truth[sel]
        out["levels"][f"{lv:.1f}"] = {
            "n": int(sel.sum()),
            "isolation_accuracy": float(ok.mean()),
            "missed": float(np.mean(labels[sel] == "none")),
            "severity_mae_when_isolated": float(np.mean(np.abs(remaining[sel][ok] - lv)))
            if ok.any() else None,
        }
    right = faulty & (labels == truth)
    out["severity_mae"] = float(np.mean(np.abs(remaining[right] - level[right])))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=200)
    ap.add_argument("--n-per-cell", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--detectors", default="rms,kalman")
    ap.add_argument("-o", "--output", default="analysis/output/hard_conditions.json")
    args = ap.parse_args(argv)

    from damperwatch.detectors.kalman import KalmanDetector
    from damperwatch.detectors.rms import RMSDetector

    t0 = time.perf_counter()
    records = make_set(args.n_healthy, args.n_per_cell, args.seed)
    print(f"{len(records)} records in {time.perf_counter() - t0:.1f} s")
    makers = {"rms": RMSDetector, "kalman": KalmanDetector,
              "kalman-2pt": lambda: KalmanDetector(points=RMSDetector().points)}
    results = {}
    for name in args.detectors.split(","):
        det = makers[name]().fit()
        t0 = time.perf_counter()
        labels = det.predict(records)
        remaining = det.remaining_fraction(records, labels)
        elapsed = time.perf_counter() - t0
        res = summarise(records, labels, remaining)
        res["seconds"] = elapsed
        res["params"] = {k: repr(v) for k, v in det.get_params().items()}
        results[name] = res
        print(f"\n{name}: {elapsed:.1f} s; false alarms {res['false_alarm_rate']:.3f} "
              f"on {res['n_healthy']} healthy; severity MAE {res['severity_mae']:.3f}")
        for lv, r in res["levels"].items():
            print(f"  level {lv}: right damper {r['isolation_accuracy']:.3f}, "
                  f"missed {r['missed']:.3f} (n={r['n']})")
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"seed": args.seed, "sensor_noise": SENSOR_NOISE,
                               "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
