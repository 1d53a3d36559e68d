"""The Kalman bank's fast path decides as the plain one does: a check on widened records.

The default path (compact steady-state filters cached across records, the
innovations of every model of a step in one blocked modal pass,
:func:`~damperwatch.detectors.kalman.modal_innovations`) against the plain
one: each model built and solved afresh (``filter_model`` and
``steady_state_filter`` uncached, the Riccati equation by the doubling as first
written, two LU solves a step), its innovations by one
:func:`scipy.signal.lfilter` per mode, the models one at a time.  Records: the
widened hard conditions (:func:`~damperwatch.datasets.conditions.widened_specs`,
every format of 100-1000 Hz and 500 m-5 km), per format healthy records and
faulty ones at the hardest levels (0.6 and 0.8 of c_b), never a tuning seed.

Prints, per record, both verdicts; then whether every label is identical, the
largest difference of the profiled log-likelihoods, per sample and relative to
the record's largest (every hypothesis, the failed damper free, held at its
grid level, and the healthy bogie with each corner held), of the fault scores
and of the severities.
Speed is measured in ``benchmarks/bench_detectors.py``, not here (the plain
path runs second and finds some of the fast path's models cached).

Usage::

    python analysis/kalman_fast_path_check.py [--per-format 10] [--seed 41] [-o FILE.json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import scipy.linalg
import scipy.signal

from damperwatch.datasets.conditions import widened_specs
from damperwatch.datasets.generate import record_for
from damperwatch.detectors import kalman
from damperwatch.detectors.kalman import KalmanDetector, filter_model, steady_state_filter


def _first_riccati(F, H, Q, R, tol=1e-13):
    """The doubling as first written (two LU solves a step, then one Newton step)."""
    A, G, X, eye = F.T.copy(), H.T @ np.linalg.solve(R, H), Q.copy(), np.eye(F.shape[0])
    while True:
        W = eye + G @ X
        WA, WG = np.linalg.solve(W, A), np.linalg.solve(W, G)
        X_new = X + A.T @ X @ WA
        G, A = G + A @ WG @ A.T, A @ WA
        done = np.abs(X_new - X).max() <= tol * np.abs(X_new).max()
        X = X_new
        if done:
            L = F @ X @ H.T @ np.linalg.inv(H @ X @ H.T + R)
            X = scipy.linalg.solve_discrete_lyapunov(F - L @ H, L @ R @ L.T + Q)
            return 0.5 * (X + X.T)


def _plain_innovations(self, keys, y, start):
    """The plain path: each model afresh, one lfilter per mode."""
    out = []
    for key in keys:
        filt = steady_state_filter.__wrapped__(filter_model.__wrapped__(*key))
        g = filt.forcing @ y
        z = np.empty_like(g)
        for i, mu in enumerate(filt.mu):
            z[i] = scipy.signal.lfilter([0.0, 1.0], [1.0, -mu], g[i])
        nu = (y - (filt.output.real @ z.real - filt.output.imag @ z.imag))[:, start:]
        out.append(kalman._Innovations(nu, filt.S, filt.logdet_S * nu.shape[1]))
    return out


def _records(per_format: int, seed: int):
    """Healthy and hardest-level faulty records of every widened format."""
    specs = widened_specs(n_healthy=4 * per_format, n_per_cell=2, seed=seed)
    out = []
    for spec in specs:
        if spec.healthy:
            idx = list(range(min(spec.n_records, per_format * 2 // 5)))
        else:
            hard = [i for i in range(spec.n_records)
                    if spec.cell(i)["state"].level in (0.6, 0.8)]
            idx = hard[:per_format - per_format * 2 // 5]
        out += [(spec, i) for i in idx]
    return out


def _verdict(det, rec):
    ev = det._scored([rec])
    return det.verdicts(ev.classes, ev.severity)[0], ev.details


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-format", type=int, default=10, help="records per format")
    parser.add_argument("--seed", type=int, default=41)
    parser.add_argument("-o", "--output", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    det = KalmanDetector().fit()
    fast_cls = KalmanDetector._innovations_batch
    rows = []
    for spec, i in _records(args.per_format, args.seed):
        rec = record_for(spec, i)
        KalmanDetector._innovations_batch = fast_cls
        fast, pf = _verdict(det, rec)
        fast_riccati = kalman.solve_riccati
        KalmanDetector._innovations_batch = _plain_innovations
        kalman.solve_riccati = _first_riccati
        try:
            plain, pp = _verdict(det, rec)
        finally:
            KalmanDetector._innovations_batch = fast_cls
            kalman.solve_riccati = fast_riccati
        faults = det.hypothesis_corners_ != ""
        pairs = ((pf.ll, pp.ll), (pf.ll_grid[:, faults], pp.ll_grid[:, faults]),
                 (pf.ll_held, pp.ll_held))
        # Per sample (a likelihood may be near 0) and relative to the largest.
        per_sample = max(float(np.max(np.abs(a - b))) for a, b in pairs) / int(pp.n[0])
        rel = max(float(np.max(np.abs(a - b))) for a, b in pairs) / float(np.abs(pp.ll).max())
        label = spec.cell(i)["state"]
        rows.append({"fs": spec.fs, "length": spec.length, "index": i,
                     "truth": f"{label.failed} {label.level:g}",
                     "fast": fast.damper, "plain": plain.damper,
                     "fault_score": [fast.fault_score, plain.fault_score],
                     "remaining": [fast.remaining_fraction, plain.remaining_fraction],
                     "same_track": bool(np.array_equal(pf.track, pp.track)),
                     "ll_rel_diff": rel, "ll_diff_per_sample": per_sample})
        r = rows[-1]
        print(f"{spec.fs:6g} Hz {spec.length:6g} m #{i:<3d} {r['truth']:8s} fast {fast.damper:4s} "
              f"({fast.fault_score:.4f})  plain {plain.damper:4s} ({plain.fault_score:.4f})  "
              f"LL diff {rel:.1e} of the largest, {per_sample:.1e} per sample", flush=True)
    summary = {
        "records": len(rows),
        "labels_identical": all(r["fast"] == r["plain"] for r in rows),
        "tracks_identical": all(r["same_track"] for r in rows),
        "max_ll_rel_diff": max(r["ll_rel_diff"] for r in rows),
        "max_ll_diff_per_sample": max(r["ll_diff_per_sample"] for r in rows),
        "max_fault_score_diff": max(abs(r["fault_score"][0] - r["fault_score"][1]) for r in rows),
        "max_remaining_diff": max(abs(r["remaining"][0] - r["remaining"][1]) for r in rows),
    }
    print(json.dumps(summary, indent=2))
    if args.output:
        with open(args.output, "w") as fh:
            json.dump({"summary": summary, "records": rows}, fh, indent=2)
    return summary


if __name__ == "__main__":
    main()
