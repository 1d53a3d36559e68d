"""Tuning recipe of the robust Kalman bank: field-like records, what each step buys.

Records (all random choices from the seed, never the stress set's seeds):
every Table 1 parameter drawn per record within +/-``mismatch`` (10 %; J_w
+/-30 %; the track under each wheel on k_r or 2 k_r, ``track_factor`` 1 or 2,
times 1 +/- 10 %), per-corner damping and stiffness within +/-5 %, vertical
sigma 1.0-2.5 mm (Gaussian synthesis), cross-level sigma uniform in 0-1 mm
with a quarter of the records at exactly 0 (both rails alike), white sensor
noise 0.01-0.03 m/s^2 plus 2 % of each channel's RMS, the geometry (a_b, b, e)
within +/-1 %, true speed 60-160 km/h, *given* speed off by up to
+/-``speed_error`` (3 %).  1 km at 200 Hz unless told.

Each detector configuration is scored once per record; the per-record
evidence (each class's best log-likelihood per sample) is kept, so margins
can be replayed offline.  Usage::

    python analysis/robust_kalman.py --n-healthy 150 --n-per-cell 5 --seed 100 \
        --configs baseline,robust --points B11,B12,B21,B22 [-o FILE]

Writes JSON (``analysis/output/robust_kalman*.json``): per configuration the
false-alarm rate on the healthy records, the right-damper rate and severity MAE
per level, with record counts.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

from damperwatch.records import Record
from damperwatch.simulators import CORNERS, BogieParameters, DamperState, TrackSettings, simulate

LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
#: Geometry from drawings (a wheelbase is known to the millimetre): +/-1 % only.
GEOMETRY = ("a_b", "b", "e")


def field_bogie(rng: np.random.Generator, mismatch: float = 0.10, j_w: float = 0.30,
                geometry: float = 0.01) -> BogieParameters:
    """Table 1 with every parameter within +/-mismatch (J_w +/-j_w, the geometry +/-1 %;
    track 1 or 2 k_r)."""
    nominal = BogieParameters()
    changes = {}
    for f in fields(BogieParameters):
        value = getattr(nominal, f.name)
        if f.name == "track_factor":
            changes[f.name] = float(rng.choice([1.0, 2.0])) * float(rng.uniform(0.9, 1.1))
        elif f.name == "J_w":
            changes[f.name] = value * float(rng.uniform(1 - j_w, 1 + j_w))
        elif f.name in GEOMETRY:
            changes[f.name] = value * float(rng.uniform(1 - geometry, 1 + geometry))
        else:
            changes[f.name] = value * float(rng.uniform(1 - mismatch, 1 + mismatch))
    return nominal.with_changes(**changes)


def field_record(label: str, level: float, seed: int, length: float = 1000.0,
                 fs: float = 200.0, mismatch: float = 0.10, speed_error: float = 0.03,
                 cross: str = "mixed") -> Record:
    """One field-like record; ``level`` is a fraction of the test bogie's own c_b.

    ``cross``: "mixed" (uniform 0-1 mm, a quarter at 0), "none" (both rails
    alike) or "some" (0.2-1 mm).
    """
    rng = np.random.default_rng([seed, 7])
    speed = float(rng.uniform(60.0, 160.0))
    sigma = float(rng.uniform(1.0e-3, 2.5e-3))
    if cross == "none":
        xl = 0.0
    elif cross == "some":
        xl = float(rng.uniform(0.2e-3, 1.0e-3))
    else:
        xl = 0.0 if rng.uniform() < 0.25 else float(rng.uniform(0.0, 1.0e-3))
    noise = float(rng.uniform(0.01, 0.03))
    damping = {c: float(rng.uniform(0.95, 1.05)) for c in CORNERS}
    stiffness = {c: float(rng.uniform(0.95, 1.05)) for c in CORNERS}
    if label != "none":
        damping[label] = level
    params = field_bogie(rng, mismatch)
    given = speed * float(1 + rng.uniform(-speed_error, speed_error))
    state = DamperState(damping, stiffness, allow_above_one=True)
    track = TrackSettings(length=length, sigma=sigma, synthesis="gaussian",
                          cross_level_sigma=xl)
    rec = simulate(speed, state, params, track=track, seed=int(rng.integers(2**31)), fs=fs)
    # Sensor noise: white, an absolute floor plus 2 % of each channel's RMS.
    amplitude = noise + 0.02 * np.sqrt(np.mean(rec.accelerations**2, axis=1, keepdims=True))
    acc = rec.accelerations + amplitude * rng.standard_normal(rec.accelerations.shape)
    meta = dict(label=label, level=level, speed_true=speed, sigma=sigma, cross_level_sigma=xl,
                noise=noise, params=params.to_dict(), damping=damping, stiffness=stiffness)
    return Record(acc, rec.fs, rec.channels, round(given), rec.analysis_start, meta)


def make_set(n_healthy: int, n_per_cell: int, seed: int, **kw) -> list[Record]:
    """Healthy records, then each damper at each level (n_per_cell each)."""
    seeds = np.random.SeedSequence(seed).generate_state(n_healthy + 4 * len(LEVELS) * n_per_cell)
    jobs = [("none", 1.0)] * n_healthy + [
        (c, lv) for lv in LEVELS for c in CORNERS for _ in range(n_per_cell)]
    return [field_record(lab, lv, int(s), **kw) for (lab, lv), s in zip(jobs, seeds)]


def configs(points: tuple[str, ...]) -> dict:
    """The detector configurations compared, step by step (each adds one change)."""
    from damperwatch.detectors.kalman import KalmanDetector

    base = dict(points=points)
    return {
        # The detector before issue 8: model speed and delay, nominal track and sensor.
        "baseline": KalmanDetector(**base, delay_range=0.0, profile_track=False),
        # + the trailing wheelset's delay profiled within +/-5 %.
        "delay": KalmanDetector(**base, profile_track=False),
        # + cross-level and sensor-noise intensities profiled (the healthy family).
        "track": KalmanDetector(**base),
        # + the bogie's common c_b, k_b, m_b, J_btheta within +/-10 %.
        "mismatch10": KalmanDetector(**base, mismatch=0.10),
        "default": KalmanDetector(**base),
    }


def summarise(records: list[Record], labels, remaining) -> dict:
    truth = np.array([r.metadata["label"] for r in records])
    level = np.array([r.metadata["level"] for r in records])
    labels = np.asarray(labels)
    healthy = truth == "none"
    out = {"false_alarm_rate": float(np.mean(labels[healthy] != "none")) if healthy.any()
           else None, "n_healthy": int(healthy.sum()), "levels": {}}
    for lv in LEVELS:
        sel = ~healthy & np.isclose(level, lv)
        if sel.any():
            ok = labels[sel] == truth[sel]
            out["levels"][f"{lv:.1f}"] = {"n": int(sel.sum()), "right": float(ok.mean()),
                                          "missed": float(np.mean(labels[sel] == "none"))}
    right = ~healthy & (labels == truth)
    out["severity_mae"] = (float(np.mean(np.abs(np.asarray(remaining)[right] - level[right])))
                           if right.any() else None)
    return out


def _score(det, records, n_jobs):
    """Per record: each class's best log-likelihood per sample, samples scored, the
    severity of the best fault, the default verdict."""
    from joblib import Parallel, delayed

    from damperwatch.detectors.base import FAULT_LABELS

    def run(chunk):
        ev = det._scored(chunk)
        prof = ev.details
        cls = det._class_ll(prof.ll) / prof.n[:, None]
        best = [FAULT_LABELS[k] for k in np.argmax(cls[:, 1:], axis=1)]
        sev = ev.severity(best)
        verdict = det._decide(ev.classes)
        se = np.broadcast_to(getattr(prof, "gap_se", np.zeros(len(chunk))), (len(chunk),))
        return [dict(cls=c.tolist(), n=int(n), best=b, severity=float(v), damper=str(d),
                     remaining=float(v) if d != "none" else 1.0, track=t.tolist(),
                     gap_se=float(e) / int(n))
                for c, n, b, v, d, t, e in zip(cls, prof.n, best, sev, verdict, prof.track, se)]

    chunks = [records[i::n_jobs] for i in range(n_jobs)]
    parts = Parallel(n_jobs=n_jobs)(delayed(run)(c) for c in chunks)
    res = [None] * len(records)
    for i, part in enumerate(parts):
        for k, v in zip(range(i, len(records), n_jobs), part):
            res[k] = v
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=150)
    ap.add_argument("--n-per-cell", type=int, default=5)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--configs", default="baseline,robust")
    ap.add_argument("--points", default="B11,B12,B21,B22")
    ap.add_argument("--cross", default="mixed", choices=["mixed", "none", "some"])
    ap.add_argument("--speed-error", type=float, default=0.03)
    ap.add_argument("--mismatch", type=float, default=0.10)
    ap.add_argument("--length", type=float, default=1000.0)
    ap.add_argument("--fs", type=float, default=200.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("-o", "--output", default="analysis/output/robust_kalman.json")
    args = ap.parse_args(argv)
    points = tuple(args.points.split(","))
    t0 = time.time()
    records = make_set(args.n_healthy, args.n_per_cell, args.seed, length=args.length,
                       fs=args.fs, mismatch=args.mismatch, speed_error=args.speed_error,
                       cross=args.cross)
    result = {"args": vars(args), "n_records": len(records), "configs": {}}
    all_cfg = configs(points)
    for name in args.configs.split(","):
        det = all_cfg[name].fit()
        t = time.time()
        res = _score(det, records, args.jobs)
        summary = summarise(records, [r["damper"] for r in res], [r["remaining"] for r in res])
        summary["seconds"] = time.time() - t
        summary["records"] = [dict(r, label=rec.metadata["label"], level=rec.metadata["level"],
                                   speed=rec.metadata["speed_true"],
                                   cross_level=rec.metadata["cross_level_sigma"])
                              for r, rec in zip(res, records)]
        result["configs"][name] = summary
        lv = summary["levels"]
        print(f"{name:>12}: FA {summary['false_alarm_rate']:.3f} (n={summary['n_healthy']}) "
              + " ".join(f"{k}:{v['right']:.2f}" for k, v in lv.items())
              + f" n/level={next(iter(lv.values()))['n'] if lv else 0}"
              f" MAE {summary['severity_mae']} ({summary['seconds']:.0f} s)", flush=True)
        Path(args.output).parent.mkdir(parents=True, exist_ok=True)
        Path(args.output).write_text(json.dumps(result, indent=1))  # after every config
    result["seconds"] = time.time() - t0
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
