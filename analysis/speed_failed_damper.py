"""The speed from the front-rear delay on bogies with a failed damper.

Three ways of reading the delay, on the same records:

* ``equal corners``: the four-equal-corners inverse filters (``estimate_speed``);
* ``true bogie``: the filters of the record's own corners (``dampers=``,
  ``springs=`` from its labels: what the per-corner filters can do at best);
* ``score``: what ``damperwatch score`` reports for a file with no speed: the
  estimate, the Kalman verdict at it, then the estimate with the verdict's
  damper (and the verdict again while the speed moves by more than 1 %, at most 3 times).

Records: every corner at 0 / 0.4 / 0.8 of c_b and healthy, 60 / 100 / 160 km/h,
Gaussian track sigma 1-2 mm, cross-level none or 0.6 mm, bogie 5 % off the model
(four-parameter family), per-corner tolerances of 5 %, noise, 1000 m at 200 Hz;
seed 2410 (fresh).

Usage::

    nice -n 10 python analysis/speed_failed_damper.py [-o analysis/output/speed_failed_damper.json]
        [--seed S] [--length M] [--fs HZ] [--perturbation F] [--realisations N]

Held out (after the loop was fixed): ``--seed 2720`` (the same recipe) and ``--seed 2721
--length 2000 --fs 500 --perturbation 0.1`` (other length, rate and bogie spread).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from damperwatch.commands.score import _fault_aware_speed, resolve_speed
from damperwatch.datasets.generate import record_for
from damperwatch.datasets.spec import DatasetSpec, Range
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.speed import estimate_speed
from damperwatch.simulators.dofs import CORNERS

sys.path.insert(0, str(Path(__file__).parent))
import stress_table

SPEC = DatasetSpec(corners=CORNERS, levels=(0.0, 0.4, 0.8), healthy=True,
                   speeds=(60.0, 100.0, 160.0), synthesis=("gaussian",),
                   sigma=Range(1e-3, 2e-3), cross_level=(0.0, 0.6e-3), length=1000.0, fs=200.0,
                   seed=2410, noise_abs=0.02, noise_rel=0.02, parameter_perturbation=0.05,
                   damper_tolerance=0.05, spring_tolerance=0.05)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="analysis/output/speed_failed_damper.json")
    ap.add_argument("--seed", type=int, default=SPEC.seed,
                    help=f"dataset seed (default {SPEC.seed}, the seed the rescoring loop was "
                         "chosen on; any other is held out)")
    ap.add_argument("--length", type=float, default=SPEC.length, help="record length [m]")
    ap.add_argument("--fs", type=float, default=SPEC.fs, help="sampling rate [Hz]")
    ap.add_argument("--perturbation", type=float, default=SPEC.parameter_perturbation,
                    help="bogie parameter perturbation (fraction, four-parameter family)")
    ap.add_argument("--realisations", type=int, default=SPEC.realisations,
                    help="records per cell (damper state x speed x cross-level)")
    args = ap.parse_args(argv)
    spec = dataclasses.replace(SPEC, seed=args.seed, length=args.length, fs=args.fs,
                               parameter_perturbation=args.perturbation,
                               realisations=args.realisations)
    det = KalmanDetector().fit(None)
    rows = []
    for i in range(spec.n_records):
        rec = record_for(spec, i)
        lab = rec.metadata["labels"]
        true = lab["true_speed_kmh"]
        bare = dataclasses.replace(rec, speed_kmh=None)
        equal = estimate_speed(bare).speed_kmh
        own = estimate_speed(bare, dampers={c: lab[f"damping_{c}"] for c in CORNERS},
                             springs={c: lab[f"spring_{c}"] for c in CORNERS}).speed_kmh
        scored, info = resolve_speed(bare, "record")
        first = det.detect([scored])[0].to_dict()
        scored, result, info = _fault_aware_speed(det, bare, scored, first, info, "record")
        rows.append({"failed": lab["failed"], "level": lab["level"], "speed_kmh": true,
                     "cross_level": lab["cross_level"],
                     "error": {"equal corners": equal / true - 1, "true bogie": own / true - 1,
                               "score": scored.speed_kmh / true - 1},
                     "verdict_first": first["damper"], "verdict": result["damper"],
                     "rescored": result is not first})
        print(i, lab["failed"], lab["level"], true,
              " ".join(f"{v:+.3f}" for v in rows[-1]["error"].values()), first["damper"],
              result["damper"], flush=True)
    summary = {}
    for level in ("healthy", 0.0, 0.4, 0.8):
        sub = [r for r in rows if (r["failed"] == "none") == (level == "healthy")
               and (level == "healthy" or r["level"] == level)]
        cell = {"n": len(sub), "right_first": sum(r["verdict_first"] == r["failed"] for r in sub),
                "right": sum(r["verdict"] == r["failed"] for r in sub),
                "rescored": sum(r["rescored"] for r in sub)}
        for way in ("equal corners", "true bogie", "score"):
            e = np.abs([r["error"][way] for r in sub])
            cell[way] = {"max_abs": float(e.max()), "median_abs": float(np.median(e)),
                         "over_3pc": int((e > 0.03).sum())}
        summary[str(level)] = cell
    out = {"spec": spec.summary(), "rows": rows, "summary": summary}
    return stress_table.save_probe(out, args.output, summary)


if __name__ == "__main__":
    raise SystemExit(main())
