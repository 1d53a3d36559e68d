"""False alarms of the monitoring history at rates too small to count: healthy runs resampled.

A vehicle's 500 healthy runs (``monitoring_targets.py``'s output) cannot show a
false-alarm rate of 1e-4 per run; drawn with replacement into long histories
they can, for that vehicle, as long as its runs are independent (they are in
simulation: each run has its own track, speed and noise).

* calibrated: the test is fitted once on the stored calibration runs, then run
  on ``--histories`` histories of ``--runs`` resampled healthy runs each;
* self-referenced: each history draws its own ``--reference-runs`` reference runs
  from the pool, is fitted on them (so the baseline's own error is in the
  figure), then tested on ``--runs`` more.

Alarms are counted over the four dampers; the rate is alarms per tested run,
with the exact 95 % Poisson interval.  A resampled history repeats the pool's
runs, so the figure is for a vehicle whose runs are like these 500, not a new one.

Usage::

    python analysis/monitoring_resample.py OUT.json [...] [--design DESIGN]
        [--histories 100] [--runs 2000] [--seed 0] [-o REPORT.md]

``DESIGN`` is one of ``monitoring_targets.DESIGNS``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from monitoring_targets import DESIGNS, design_test
from scipy.stats import chi2


def false_alarms(res: dict, design: str, histories: int, runs: int, reference_runs: int,
                 seed: int) -> dict:
    """Alarms and tested runs of both baselines on resampled healthy runs of one output."""
    pr = res["per_run"]
    h_r, h_v = np.array(pr["healthy_remaining"]), np.array(pr["healthy_speed"])
    h_verdict = np.array(pr["healthy_verdict"], dtype=object)
    Test, kwargs = design_test(design)
    gate = design != "mild"
    rng = np.random.default_rng([seed, int(res["vehicle_seed"])])
    cal = Test(**kwargs).fit(np.array(pr["calibration_remaining"]),
                             speed_kmh=np.array(pr["calibration_speed"]))
    out = {"calibrated": [0, 0], "self-referenced": [0, 0]}
    for _ in range(histories):
        idx = rng.integers(len(h_r), size=runs)
        trends = cal.run(h_r[idx], speed_kmh=h_v[idx],
                         verdicts=list(h_verdict[idx]) if gate else None)
        out["calibrated"][0] += sum(len(t.alarms) for t in trends)
        out["calibrated"][1] += runs
        idx = rng.integers(len(h_r), size=reference_runs + runs)
        ref = idx[:reference_runs]
        own = Test(**kwargs).fit(h_r[ref], speed_kmh=h_v[ref])
        trends = own.run(h_r[idx], start=reference_runs, speed_kmh=h_v[idx],
                         verdicts=list(h_verdict[idx]) if gate else None)
        out["self-referenced"][0] += sum(len(t.alarms) for t in trends)
        out["self-referenced"][1] += runs
    return out


def poisson_interval(k: int) -> tuple[float, float]:
    """Exact 95 % interval of a Poisson count ``k``."""
    lo = 0.0 if k == 0 else chi2.ppf(0.025, 2 * k) / 2
    return lo, chi2.ppf(0.975, 2 * k + 2) / 2


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outputs", nargs="+", type=Path)
    ap.add_argument("--design", choices=DESIGNS, default="current")
    ap.add_argument("--histories", type=int, default=100)
    ap.add_argument("--runs", type=int, default=2000, help="tested runs per history")
    ap.add_argument("--reference-runs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("-o", "--output", type=Path)
    args = ap.parse_args(argv)
    lines = ["| output | design | baseline | alarms / tested runs | per 1000 runs (95 % int.) |",
             "| --- | --- | --- | --- | --- |"]
    for path in args.outputs:
        res = json.loads(path.read_text())
        got = false_alarms(res, args.design, args.histories, args.runs, args.reference_runs,
                           args.seed)
        for base, (k, n) in got.items():
            lo, hi = poisson_interval(k)
            lines.append(f"| {path.stem} | {args.design} | {base} | {k}/{n} | "
                         f"{1000 * k / n:.3f} ({1000 * lo / n:.3f}-{1000 * hi / n:.3f}) |")
        print(lines[-2], lines[-1], sep="\n", flush=True)
    text = "\n".join(lines) + "\n"
    if args.output:
        args.output.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
