"""The Kalman bank's results before and after a speed change: equal to rounding?

A change to how the bank builds its models (``filter_model``,
``steady_state_filter``: the discretisation, the Riccati solver, the modal
form) or runs them (``modal_innovations``) must leave every result where it
was, up to rounding.  This script stores, once, with the code as it was
(``--save``), and compares, after each change (``--compare``):

* per record, for the default four points, for ("B21", "B22") and for all
  five points, ``KalmanDetector(points=...).decision_statistic`` and the
  profiled ``log_likelihood`` of every hypothesis (both from one pass of the
  bank, :meth:`KalmanDetector._scan`, as the public methods compute them);
* ``F``, ``H``, ``Q`` (:func:`~damperwatch.detectors.kalman.filter_model`) and
  ``P``, ``K``, ``S`` (:func:`~damperwatch.detectors.kalman.steady_state_filter`)
  of a few models the bank really builds (healthy, failed dampers, nuisance
  sensitivities; both rails alike and rough cross-level; 100 and 200 Hz),
  each built afresh (caches bypassed).

Records: 20 of the widened hard conditions
(:func:`~damperwatch.datasets.conditions.widened_specs` ``(40, 4, 2300)``,
every format of 100-1000 Hz and 500 m-5 km, generated into the stress cache
of ``analysis/stress_table.py``), per format two healthy records and three
faulty ones (two at the hardest levels 0.6 and 0.8 of c_b, one lower).  Seed
2300 is this check's own; no default was tuned on it.

Tolerances (``--compare`` fails, exit 1, beyond them): decision statistic
1e-7 absolute (log-likelihood per sample), log-likelihoods 1e-6 relative (to
the record's largest), ``F``, ``Q``, ``P``, ``K``, ``S`` 1e-9 relative (the
largest difference over the largest entry).

Usage::

    python analysis/kalman_rounding_check.py --save /tmp/kalman_reference.npz
    python analysis/kalman_rounding_check.py --compare /tmp/kalman_reference.npz
    python analysis/kalman_rounding_check.py --compare /tmp/kalman_reference.npz \
        --perturb-q 1e-15    # the floor: Q changed at its own rounding

The floor matters: ``P`` is only defined to about 1e-7 of its largest entry
by the Riccati equation's conditioning, so a change of ``Q`` at 1e-15 (what
any other exact discretisation leaves) already moves ``P`` and ``K`` by
1e-7 to 1e-6 and the decision statistic by several 1e-7.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.base import check_records
from damperwatch.detectors.kalman import (
    KalmanDetector,
    filter_model,
    steady_state_filter,
)

#: The point sets checked.
POINT_SETS: tuple[tuple[str, ...], ...] = (("B11", "B12", "B21", "B22"), ("B21", "B22"),
                                           ("B", "B11", "B12", "B21", "B22"))
#: Tolerances: decision statistic (absolute), log-likelihoods (relative), matrices
#: (relative to their largest entry).
TOL_STATISTIC, TOL_LL, TOL_MATRIX = 1e-7, 1e-6, 1e-9
#: Models checked: (speed [km/h], fs [Hz], (delay factor, cross-level sigma [m],
#: sensor noise [m/s^2]), bank indices: 0 healthy, 1-20 failed dampers, 21-30 the
#: nuisance sensitivities).
MODELS = ((140.0, 100.0, (1.0, 0.7e-3, 0.02), (0, 3, 12, 20, 21, 29)),
          (73.0, 100.0, (0.97, 0.07e-3, 0.007), (0, 1, 24)),
          (118.0, 200.0, (1.0333, 1.4e-3, 0.056), (0, 8, 30)))


def _records():
    specs = widened_specs(40, 4, 2300)
    records = load_records(specs, Path("/tmp/damperwatch-stress-cache"), 1)
    out, k = [], 0
    for spec in specs:
        part = records[k:k + spec.n_records]
        k += spec.n_records
        if spec.healthy:
            out += part[:2]
            continue
        levels = [spec.cell(i)["state"].level for i in range(spec.n_records)]
        hard = [i for i, lv in enumerate(levels) if lv in (0.6, 0.8)][:2]
        low = [i for i, lv in enumerate(levels) if lv < 0.6][:1]
        out += [part[i] for i in hard + low]
    return out


def _matrices() -> dict[str, np.ndarray]:
    out = {}
    for speed, fs, track, indices in MODELS:
        det = KalmanDetector().fit()
        keys = det._bank_keys(speed, fs, track)
        for i in indices:
            model = filter_model.__wrapped__(*keys[i])
            filt = steady_state_filter.__wrapped__(model)
            tag = f"{speed:g}kmh_{fs:g}Hz_{i}"
            for name, a in (("F", model.F), ("H", model.H), ("Q", model.Q), ("P", filt.P),
                            ("K", filt.K), ("S", filt.S)):
                out[f"{tag}_{name}"] = np.array(a)
    return out


def _scores(records) -> dict[str, np.ndarray]:
    out = {}
    for points in POINT_SETS:
        det = KalmanDetector(points=points).fit()
        stats, lls = [], []
        for rec in records:
            prof = det._scan(check_records([rec], det.points_))
            stats.append(det._statistic(prof)[0])
            lls.append(prof.ll[0])
        tag = "-".join(points)
        out[f"stat_{tag}"] = np.array(stats)
        out[f"ll_{tag}"] = np.array(lls)
    return out


def _perturb_q(eps: float) -> None:
    """Make ``filter_model`` build every Q perturbed by a relative ``eps`` (seeded)."""
    from damperwatch.detectors import kalman

    discretise = kalman.discretise

    def perturbed(A, W, dt):
        F, Q = discretise(A, W, dt)
        U = np.random.default_rng(0).uniform(-1.0, 1.0, Q.shape)
        return F, Q * (1.0 + eps * (U + U.T))

    kalman.discretise = perturbed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", help="store the reference figures in this .npz file")
    group.add_argument("--compare", help="compare with the reference in this .npz file")
    parser.add_argument("--perturb-q", type=float, default=0.0, metavar="EPS",
                        help="multiply every model's Q by 1 + EPS (U + U') with U uniform "
                             "in [-1, 1] (seeded): how far a rounding-level change of the "
                             "model moves the figures (the floor of any comparison)")
    args = parser.parse_args(argv)
    if args.perturb_q:
        _perturb_q(args.perturb_q)
    start = time.perf_counter()
    records = _records()
    now = {**_matrices(), **_scores(records)}
    print(f"{len(records)} records x {len(POINT_SETS)} point sets, "
          f"{sum(k.endswith('_F') for k in now)} models in {time.perf_counter() - start:.1f} s")
    if args.save:
        np.savez(args.save, **now)
        print(f"reference written to {args.save}")
        return 0
    ref = dict(np.load(args.compare))
    worst: dict[str, tuple[float, str]] = {}
    for key, b in ref.items():
        a = now[key]
        if key.startswith("stat_"):
            kind, d = "decision statistic (abs)", float(np.max(np.abs(a - b)))
        elif key.startswith("ll_"):
            kind = "log-likelihood (rel)"
            d = float(np.max(np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)))
        else:
            kind = f"{key.rsplit('_', 1)[1]} (rel)"
            d = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
        if d > worst.get(kind, (-1.0, ""))[0]:
            worst[kind] = (d, key)
    limits = {"decision statistic (abs)": TOL_STATISTIC, "log-likelihood (rel)": TOL_LL}
    ok = True
    for kind, (d, key) in sorted(worst.items()):
        limit = limits.get(kind, TOL_MATRIX)
        ok &= d <= limit
        print(f"  {kind:28s} max diff {d:9.2e}  (limit {limit:.0e}, at {key})"
              f"{'' if d <= limit else '  EXCEEDED'}")
    print("all within the tolerances" if ok else "SOME DIFFERENCES EXCEED THE TOLERANCES")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
