"""The Kalman bank's results before and after a speed change: equal to rounding?

A change to how the bank builds its models (``filter_model``,
``steady_state_filter``: the discretisation, the Riccati solver, the modal
form) or runs them (``modal_innovations``) must leave every result where it
was, up to rounding.  This script stores, with the code as it was
(``--save``, or ``--reference REV``: that git revision's package, taken from
git into a temporary directory and run in a fresh process), and compares,
after each change (``--compare``, or after ``--reference``):

* per record, for the default four points, for ("B21", "B22") and for all
  five points: ``KalmanDetector(points=...).decision_statistic``, the
  profiled ``log_likelihood`` of every hypothesis, the best hypothesis, the
  declared damper and the severity (remaining fraction) of the best failed
  damper (all from one pass of the bank, :meth:`KalmanDetector._evidence`, as
  ``detect`` computes them);
* ``F``, ``H``, ``Q`` (:func:`~damperwatch.detectors.kalman.filter_model`) and
  ``P``, ``K``, ``S`` (:func:`~damperwatch.detectors.kalman.steady_state_filter`)
  of a few models the bank really builds (healthy, failed dampers, nuisance
  sensitivities; both rails alike and rough cross-level; 100 and 200 Hz),
  each built afresh (caches bypassed).

Records: 44 of the widened hard conditions
(:func:`~damperwatch.datasets.conditions.widened_specs` ``(40, 4, 2300)``, four
formats of 100-1000 Hz and 500 m-5 km, speeds drawn in 60-160 km/h, generated
into ``--cache``), per format four healthy records and seven faulty ones (five at
0.6 and 0.8 of c_b, the hardest, the four corners among them; two lower).
Seed 2300 is this check's own; no default was tuned on it.

Tolerances (exit 1 beyond them): decision statistic 1e-5 absolute
(log-likelihood per sample) and severity 1e-5 absolute (fraction of c_b); best
hypothesis, declared damper and best failed damper equal; log-likelihoods
1e-6 relative (to the record's largest); ``F``, ``H``, ``Q``, ``S`` 1e-7 relative (the largest
difference over the largest entry), ``P`` and ``K`` 1e-5 (what the Riccati
equation's conditioning leaves: scipy's own solutions have residuals of 1e-8
to 1e-6 of ``|P|``), and the Riccati residual of ``P`` at most 1.5 times the
reference's (as accurate).

Usage::

    python analysis/kalman_rounding_check.py --reference 65b9a2b \
        --json analysis/output/kalman_kspeed_check.json
    python analysis/kalman_rounding_check.py --save /tmp/kalman_reference.npz
    python analysis/kalman_rounding_check.py --compare /tmp/kalman_reference.npz
    python analysis/kalman_rounding_check.py --compare /tmp/kalman_reference.npz \
        --perturb-q 1e-15    # the floor: Q changed at its own rounding
    python analysis/kalman_rounding_check.py --reference 254299c --strict \
        --json analysis/output/kalman_kspeed2_check.json
    python analysis/kalman_rounding_check.py --compare /tmp/kalman_reference.npz \
        --perturb-newton 1e-14    # the floor of any other Riccati iteration

``--strict`` (round kspeed2) holds the decision statistic and the severity
within 1e-8 instead of 1e-5, the log-likelihoods within 1e-12 relative, and
also counts the arrays that are equal bit for bit.  ``--seed`` draws the
records from another seed of the widened conditions (same selection).
``--perturb-newton EPS`` starts the Riccati solver's final Newton step from
the doubling's iterate times ``1 + EPS (U + U')``: what a solver that reaches
the same solution by another route (a warm start, another doubling) leaves of
the results, however accurate it is.

The floor matters: ``P`` is only defined to about 1e-7 of its largest entry
by the Riccati equation's conditioning, so a change of ``Q`` at 1e-15 (what
any other exact discretisation leaves) already moves ``P`` and ``K`` by
1e-7 to 1e-6 and the decision statistic by several 1e-7 (1.6e-6 on the 20
records of the first version of this check).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.base import FAULT_LABELS, LABELS, check_records
from damperwatch.detectors.kalman import (
    KalmanDetector,
    filter_model,
    steady_state_filter,
)

#: The point sets checked.
POINT_SETS: tuple[tuple[str, ...], ...] = (("B11", "B12", "B21", "B22"), ("B21", "B22"),
                                           ("B", "B11", "B12", "B21", "B22"))
#: Tolerances: decision statistic and severity (absolute), log-likelihoods (relative),
#: F, H, Q and S (relative to their largest entry), P and K (the same: the Riccati
#: equation's conditioning floor, see the module docstring), and the Riccati residual
#: of P now over that of the reference's P (as accurate).
TOL_STATISTIC, TOL_SEVERITY, TOL_LL, TOL_MATRIX = 1e-5, 1e-5, 1e-6, 1e-7
TOL_RICCATI, TOL_RESIDUAL_RATIO = 1e-5, 1.5
#: ``--strict``: decision statistic and severity (absolute), log-likelihoods (relative).
STRICT_STATISTIC, STRICT_LL = 1e-8, 1e-12
#: The check's own seed of the widened conditions (``--seed``).
SEED = 2300
#: Records per format: healthy, faulty (of which ``N_LOW`` below 0.6 of c_b).
PER_FORMAT, N_LOW = (4, 7), 2
#: Models checked: (speed [km/h], fs [Hz], (delay factor, cross-level sigma [m],
#: sensor noise [m/s^2]), bank indices: 0 healthy, 1-20 failed dampers, 21-30 the
#: nuisance sensitivities).
MODELS = ((140.0, 100.0, (1.0, 0.7e-3, 0.02), (0, 3, 12, 20, 21, 29)),
          (73.0, 100.0, (0.97, 0.07e-3, 0.007), (0, 1, 24)),
          (118.0, 200.0, (1.0333, 1.4e-3, 0.056), (0, 8, 30)))
DEFAULT_CACHE = Path("/tmp/kspeed-cache")


def _records(cache: Path, seed: int = SEED):
    """Per format ``PER_FORMAT`` healthy and faulty records (faulty: the four corners,
    levels 0.6 and 0.8 first), and a description of each (dict)."""
    specs = widened_specs(40, 4, seed)
    records = load_records(specs, cache, 1)
    out, about, k = [], [], 0
    n_healthy, n_faulty = PER_FORMAT
    for spec in specs:
        part = records[k:k + spec.n_records]
        k += spec.n_records
        states = [spec.cell(i)["state"] for i in range(spec.n_records)]
        if spec.healthy:
            out += part[:n_healthy]
            about += [_describe(r, s) for r, s in zip(part[:n_healthy], states)]
            continue
        hard = [i for i, st in enumerate(states) if st.level in (0.6, 0.8)]
        low = [i for i, st in enumerate(states) if st.level < 0.6]
        picked, corners = [], set()
        for i in hard + hard:  # every corner before a second record of one
            if i not in picked and len(picked) < n_faulty - N_LOW and (
                    states[i].failed not in corners or len(corners) == 4):
                picked.append(i)
                corners.add(states[i].failed)
        picked += low[::5][:N_LOW]  # lower levels, other corners
        out += [part[i] for i in sorted(picked)]
        about += [_describe(part[i], states[i]) for i in sorted(picked)]
    return out, about


def _describe(rec, state) -> dict:
    return {"fs": rec.fs, "length_m": round(rec.duration * rec.speed_kmh / 3.6),
            "speed_kmh": round(rec.speed_kmh, 2), "damper": state.failed or "none",
            "level": state.level if state.failed else 1.0}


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
            out[f"{tag}_residual"] = np.array(_riccati_residual(model, filt.P))
    return out


def _riccati_residual(model, P: np.ndarray) -> float:
    """Largest entry of the Riccati equation's residual at ``P``, relative to ``|P|``."""
    F, H, Q, R = model.F, model.H, model.Q, model.R
    res = F @ P @ F.T - F @ P @ H.T @ np.linalg.solve(H @ P @ H.T + R, H @ P @ F.T) + Q - P
    return float(np.abs(res).max() / np.abs(P).max())


def _scores(records) -> dict[str, np.ndarray]:
    """Per point set: statistic, log-likelihoods, best hypothesis, declared damper (index
    in LABELS), best failed damper (index) and its severity, per record."""
    out = {}
    for points in POINT_SETS:
        det = KalmanDetector(points=points).fit()
        stats, lls, best, declared, fault, severity, seconds = [], [], [], [], [], [], []
        for rec in records:
            start = time.perf_counter()
            ev = det._evidence(check_records([rec], det.points_))
            prof = ev.details
            stats.append(det._statistic(prof)[0])
            lls.append(prof.ll[0])
            best.append(int(np.argmax(prof.ll[0])))
            declared.append(LABELS.index(str(det._decide(ev.classes)[0])))
            worst = FAULT_LABELS[int(np.argmax(ev.classes[0, 1:]))]
            fault.append(LABELS.index(worst))
            severity.append(ev.severity([worst])[0])
            seconds.append(time.perf_counter() - start)
        tag = "-".join(points)
        for name, values in (("stat", stats), ("ll", lls), ("best", best),
                             ("declared", declared), ("fault", fault),
                             ("severity", severity), ("seconds", seconds)):
            out[f"{name}_{tag}"] = np.array(values)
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


def _perturb_newton(eps: float) -> None:
    """Make the Riccati solver's final Newton step solve its Stein equation with the
    closed loop and the right-hand side perturbed by a relative ``eps`` (seeded): what
    the step sees when the iterate it starts from comes by another route (a warm start,
    another doubling) and agrees with the doubling's only to ``eps``."""
    from damperwatch.detectors import riccati

    stein = riccati.stein

    def perturbed(a, q):
        U = np.random.default_rng(1).uniform(-1.0, 1.0, a.shape)
        return stein(a * (1.0 + eps * U), q * (1.0 + eps * (U + U.T)))

    riccati.stein = perturbed


def _reference(revision: str, path: Path, cache: Path, seed: int = SEED) -> None:
    """Run ``--save path`` with the package of git ``revision`` in a fresh process."""
    root = Path(__file__).resolve().parent.parent
    archive = subprocess.run(["git", "-C", str(root), "archive", revision, "damperwatch"],
                             capture_output=True, check=True).stdout
    with tempfile.TemporaryDirectory() as tmp:
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(tmp, filter="data")
        env = {**os.environ, "PYTHONPATH": tmp}
        subprocess.run([sys.executable, str(Path(__file__).resolve()), "--save", str(path),
                        "--cache", str(cache), "--seed", str(seed)], env=env, cwd=tmp,
                       check=True)


def _compare(ref: dict, now: dict, strict: bool = False) -> tuple[dict, bool]:
    worst: dict[str, tuple[float, str]] = {}
    identical: dict[str, list[int]] = {}  # kind -> [arrays equal bit for bit, arrays]
    for key, b in ref.items():
        if key.startswith("seconds_"):
            continue
        a = now[key]
        group = key.split("_")[0] if not key[0].isdigit() else key.rsplit("_", 1)[1]
        count = identical.setdefault(group, [0, 0])
        count[0] += int(np.array_equal(a, b))
        count[1] += 1
        if key.startswith("stat_"):
            kind, d = "decision statistic (abs)", float(np.max(np.abs(a - b)))
        elif key.startswith("severity_"):
            kind, d = "severity (abs)", float(np.max(np.abs(a - b)))
        elif key.startswith(("best_", "declared_", "fault_")):
            kind, d = f"{key.split('_')[0]} (records differing)", float(np.sum(a != b))
        elif key.endswith("_residual"):
            kind, d = "Riccati residual (now / ref)", float(a / b)
        elif key.startswith("ll_"):
            kind = "log-likelihood (rel)"
            d = float(np.max(np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)))
        else:
            kind = f"{key.rsplit('_', 1)[1]} (rel)"
            d = float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
        if d > worst.get(kind, (-1.0, ""))[0]:
            worst[kind] = (d, key)
    ref_res = [float(ref[k]) for k in ref if k.endswith("_residual")]
    now_res = [float(now[k]) for k in now if k.endswith("_residual")]
    if ref_res:
        print(f"  Riccati residuals of the reference's P: {min(ref_res):.1e} to "
              f"{max(ref_res):.1e} of |P|; now {min(now_res):.1e} to {max(now_res):.1e}")
    limits = {"P (rel)": TOL_RICCATI, "K (rel)": TOL_RICCATI,
              "Riccati residual (now / ref)": TOL_RESIDUAL_RATIO,
              "decision statistic (abs)": STRICT_STATISTIC if strict else TOL_STATISTIC,
              "severity (abs)": STRICT_STATISTIC if strict else TOL_SEVERITY,
              "log-likelihood (rel)": STRICT_LL if strict else TOL_LL,
              "best (records differing)": 0.0,
              "declared (records differing)": 0.0, "fault (records differing)": 0.0}
    print("  equal bit for bit: " + ", ".join(f"{kind} {k}/{n}" for kind, (k, n)
                                              in sorted(identical.items())))
    ok, summary = True, {}
    for kind, (d, key) in sorted(worst.items()):
        limit = limits.get(kind, TOL_MATRIX)
        ok &= d <= limit
        summary[kind] = {"max_difference": d, "limit": limit, "at": key}
        print(f"  {kind:30s} max diff {d:9.2e}  (limit {limit:.2g}, at {key})"
              f"{'' if d <= limit else '  EXCEEDED'}")
    summary["bit_identical"] = {kind: {"equal": k, "arrays": n}
                                for kind, (k, n) in identical.items()}
    return summary, ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", help="store the reference figures in this .npz file")
    group.add_argument("--compare", help="compare with the reference in this .npz file")
    group.add_argument("--reference", metavar="REV",
                       help="compute the reference with the package of this git revision "
                            "(fresh process), then compare")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                        help=f"record cache directory (default {DEFAULT_CACHE})")
    parser.add_argument("--json", help="with --compare/--reference: write the figures here")
    parser.add_argument("--perturb-q", type=float, default=0.0, metavar="EPS",
                        help="multiply every model's Q by 1 + EPS (U + U') with U uniform "
                             "in [-1, 1] (seeded): how far a rounding-level change of the "
                             "model moves the figures (the floor of any comparison)")
    parser.add_argument("--perturb-newton", type=float, default=0.0, metavar="EPS",
                        help="perturb the Riccati solver's final Newton step (its closed "
                             "loop and right-hand side) by a relative EPS, seeded: the floor "
                             "of any other route to the same Riccati solution")
    parser.add_argument("--strict", action="store_true",
                        help=f"decision statistic and severity within {STRICT_STATISTIC:g}, "
                             f"log-likelihoods within {STRICT_LL:g} relative")
    parser.add_argument("--seed", type=int, default=SEED,
                        help=f"seed of the widened conditions the records come from "
                             f"(default {SEED}, the check's own)")
    args = parser.parse_args(argv)
    if args.perturb_q:
        _perturb_q(args.perturb_q)
    if args.perturb_newton:
        _perturb_newton(args.perturb_newton)
    ref_path = args.compare
    if args.reference:
        tmp = tempfile.NamedTemporaryFile(suffix=".npz", delete=False)
        tmp.close()
        ref_path = tmp.name
        start = time.perf_counter()
        _reference(args.reference, Path(ref_path), args.cache, args.seed)
        print(f"reference ({args.reference}) in {time.perf_counter() - start:.1f} s")
    start = time.perf_counter()
    records, about = _records(args.cache, args.seed)
    now = {**_matrices(), **_scores(records)}
    print(f"{len(records)} records x {len(POINT_SETS)} point sets, "
          f"{sum(k.endswith('_F') for k in now)} models in {time.perf_counter() - start:.1f} s")
    if args.save:
        np.savez(args.save, **now)
        print(f"reference written to {args.save}")
        return 0
    ref = dict(np.load(ref_path))
    if args.reference:
        os.unlink(ref_path)
    summary, ok = _compare(ref, now, args.strict)
    print("all within the tolerances" if ok else "SOME DIFFERENCES EXCEED THE TOLERANCES")
    if args.json:
        per_set = {}
        for points in POINT_SETS:
            tag = "-".join(points)
            per_set[tag] = {
                "max_abs_statistic_difference": float(np.max(np.abs(
                    now[f"stat_{tag}"] - ref[f"stat_{tag}"]))),
                "records": [{**about[i], "statistic_reference": float(ref[f"stat_{tag}"][i]),
                             "statistic_now": float(now[f"stat_{tag}"][i]),
                             "best_hypothesis": int(now[f"best_{tag}"][i]),
                             "declared": LABELS[int(now[f"declared_{tag}"][i])],
                             "severity_reference": float(ref[f"severity_{tag}"][i]),
                             "severity_now": float(now[f"severity_{tag}"][i]),
                             "seconds_reference": float(ref[f"seconds_{tag}"][i]),
                             "seconds_now": float(now[f"seconds_{tag}"][i])}
                            for i in range(len(records))]}
        out = {"reference": args.reference or args.compare, "n_records": len(records),
               "point_sets": per_set, "worst": summary, "within_tolerances": bool(ok),
               "perturb_q": args.perturb_q, "perturb_newton": args.perturb_newton,
               "strict": args.strict, "seed": args.seed}
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"written to {args.json}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
