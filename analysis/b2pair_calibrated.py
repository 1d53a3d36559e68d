"""B21,B22 on bogies calibrated on their own healthy runs (protocol 6).

The oracle of ``b2pair_oracle.py`` (told each record's bogie and true speed) finds the
failed damper from the two rear-axle points at item 2's targets, where the installed
bank, which must allow for any bogie within +/-10 % of Table 1, does not.  A user cannot
tell the bank the bogie, but can calibrate it on the bogie's own healthy runs
(:func:`damperwatch.detectors.calibration.calibrate`).  This script measures what that
buys, on bogies and records never used for anything else:

* **the bogies**: ``--bogies`` of them, each drawn once from item 1's family
  (:data:`~damperwatch.datasets.conditions.HARD_CONDITIONS`: every perturbable
  parameter uniform within +/-10 %, J_w +/-30 %, a_b, b, e +/-1 %), bogie ``k`` from
  seed ``--seed + k``;
* **calibration**: 30 healthy runs of the bogie (``required_records(0.01)``), 1 km at
  200 Hz, every other condition of item 1 drawn per run (speed 60-160 km/h, logged
  to +/-3 %, sigma 1.0-2.2 mm, cross-level 0-1 mm and none in a quarter, track factor 1
  or 2, each corner's damper and spring within +/-5 %, noise);
  ``calibrate(runs, "kalman", points=("B21", "B22"))`` identifies c_b, k_b, m_b and
  J_btheta; then the bank at the identified bogie with its nuisance box narrowed to
  ``NARROW_MISMATCH`` (the identification's error, not the family's spread), its margin
  by ``calibrate``'s default rule (``prior``: the table's B21,B22 margin unless the
  bogie's own runs demand more);
* **test**: per bogie and per widened format (100 Hz / 5 km, 200 Hz / 500 m,
  500 Hz / 2 km, 1000 Hz / 1 km) ``N_HEALTHY`` healthy records and one per damper at
  each of ``LEVELS``, the same conditions, scored by the calibrated bank and by the
  installed one (``KalmanDetector(points=("B21", "B22"))``, no calibration).

Nothing is set from the test records: ``NARROW_MISMATCH``, the levels, the counts and
the rule were fixed in ``analysis/output/b2pair_calibrated/protocol.md`` before the
first bogie was drawn.

Usage::

    nice -n 10 python analysis/b2pair_calibrated.py --part 0/2   # and 1/2, in parallel
    python analysis/b2pair_calibrated.py --report
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pairs640_heldout as p640

from damperwatch.datasets.conditions import HARD_CONDITIONS, WIDENED_FORMATS, condition_specs
from damperwatch.datasets.generate import record_for
from damperwatch.detectors.calibration import calibrate, identify_bogie
from damperwatch.detectors.evaluation import record_labels
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import POINT_SET_MARGINS
from damperwatch.detectors.registry import make_detector
from damperwatch.simulators.parameters import BogieParameters

OUT = Path("analysis/output/b2pair_calibrated")
POINTS = ("B21", "B22")
#: Half-width of the calibrated bank's bogie box (c_b, k_b, m_b, J_btheta; fraction).
NARROW_MISMATCH = 0.03
LEVELS = (0.0, 0.2, 0.4)
N_HEALTHY = 4  # healthy test records per bogie and format
N_CALIBRATION = 30
CALIBRATION_FORMAT = (200.0, 1000.0)  # (fs [Hz], length [m])
SEED = 2821
BOGIES = 20


def draw_bogie(seed: int) -> BogieParameters:
    """A bogie of item 1's family: each perturbed parameter uniform within its width."""
    rng = np.random.default_rng(seed)
    nominal = BogieParameters()
    widths = dict(HARD_CONDITIONS["perturbation_widths"])
    width = HARD_CONDITIONS["parameter_perturbation"]
    return nominal.with_changes(**{
        p: getattr(nominal, p) * (1 + widths.get(p, width) * float(rng.uniform(-1, 1)))
        for p in HARD_CONDITIONS["perturbed"]})


def _base(bogie: BogieParameters) -> dict:
    """Item 1's per-record conditions on one fixed bogie."""
    return {**HARD_CONDITIONS, "params": bogie, "parameter_perturbation": 0.0,
            "perturbed": (), "perturbation_widths": ()}


def bogie_records(k: int, seed: int = SEED) -> tuple[BogieParameters, list, list]:
    """Bogie ``k``: its parameters, its calibration runs and its test records."""
    bogie = draw_bogie(seed + k)
    run_seed = 1000 * (seed + k)  # distinct from every evaluation seed (< 10^4)
    fs, length = CALIBRATION_FORMAT
    (spec,) = condition_specs(N_CALIBRATION, 0, run_seed, base=_base(bogie), part=0,
                              fs=fs, length=length)
    calibration = [record_for(spec, i) for i in range(spec.n_records)]
    test = []
    for j, (fs, length) in enumerate(WIDENED_FORMATS, start=1):
        for s in condition_specs(N_HEALTHY, 1, run_seed, base=_base(bogie), part=j, fs=fs,
                                 length=length, levels=LEVELS):
            test += [record_for(s, i) for i in range(s.n_records)]
    return bogie, calibration, test


def _score(det, records) -> dict:
    """``pairs640_heldout.score_detector`` and the fitted margin the statistic must
    exceed."""
    return {"margin": float(det.margin_), **p640.score_detector(det, records)}


def run_bogie(k: int, seed: int = SEED) -> dict:
    t0 = time.perf_counter()
    bogie, calibration, test = bogie_records(k, seed)
    # As calibrate(..., points=POINTS) identified before MIN_IDENTIFY_POINTS (b2ab2a0).
    found, _ = identify_bogie(calibration,
                              lambda p: make_detector("kalman", params=p, points=POINTS),
                              BogieParameters())
    t_identify = time.perf_counter() - t0
    cal = calibrate(calibration, "kalman", points=POINTS, params=found, identify=False,
                    mismatch=NARROW_MISMATCH)
    t_calibrate = time.perf_counter() - t0
    labels = [record_labels(r) for r in test]
    out = {"bogie": k, "seed": seed + k, "truth": bogie.to_dict(), "identified": found.to_dict(),
           "margin": cal.margin, "table_margin": POINT_SET_MARGINS[POINTS],
           "calibration_evidence_max": float(np.max(cal.evidence)),
           "failed": [str(lab["failed"]) for lab in labels],
           "level": [float(lab["level"]) for lab in labels],
           "true_speed_kmh": [float(lab["true_speed_kmh"]) for lab in labels],
           "speed_kmh": [r.speed_kmh for r in test],
           "n_samples": [int(r.analysed().shape[1]) for r in test],
           "seconds_identify": t_identify, "seconds_calibrate": t_calibrate - t_identify}
    t1 = time.perf_counter()
    out["calibrated"] = _score(cal.detector, test)
    t2 = time.perf_counter()
    out["installed"] = _score(KalmanDetector(points=POINTS).fit(None), test)
    out["seconds_calibrated"], out["seconds_installed"] = t2 - t1, time.perf_counter() - t2
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="0/1", help="K/N: bogies K, K+N, ...")
    ap.add_argument("--bogies", type=int, default=BOGIES)
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    if args.report:
        print(report(args.seed))
        return 0
    part, parts = (int(v) for v in args.part.split("/"))
    OUT.mkdir(parents=True, exist_ok=True)
    for k in range(part, args.bogies, parts):
        path = OUT / f"bogie{args.seed + k}.json"
        if path.exists():
            continue
        result = run_bogie(k, args.seed)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(result, indent=1))
        tmp.replace(path)
        print(f"bogie {k}: margin {result['margin']:.4f}, "
              f"{result['seconds_identify']:.0f} + {result['seconds_calibrate']:.0f} s "
              f"calibration, {result['seconds_calibrated']:.0f} / "
              f"{result['seconds_installed']:.0f} s test", flush=True)
    return 0


def _interval(k: int, n: int) -> str:
    """k/n with its exact (Clopper-Pearson) 95 % interval."""
    from scipy.stats import beta

    lo = beta.ppf(0.025, k, n - k + 1) if k > 0 else 0.0
    hi = beta.ppf(0.975, k + 1, n - k) if k < n else 1.0
    return f"{k}/{n} ({100 * k / n:.1f} %, {100 * lo:.1f}-{100 * hi:.1f})"


def report(seed: int = SEED) -> str:
    """The protocol's tables from every finished bogie, in the order of k."""
    done = sorted(OUT.glob("bogie[0-9]*.json"), key=lambda p: int(p.stem[5:]))
    rows = [json.loads(p.read_text()) for p in done]
    if not rows:
        return "no bogie finished"
    failed = np.concatenate([r["failed"] for r in rows])
    level = np.concatenate([r["level"] for r in rows])
    speed = np.concatenate([r["true_speed_kmh"] for r in rows])
    healthy = failed == "none"
    lines = [f"# Protocol 6: B21,B22 on {len(rows)} calibrated bogies (seeds "
             f"{rows[0]['seed']}-{rows[-1]['seed']})", "",
             f"{int(healthy.sum())} healthy and {int((~healthy).sum())} faulty test records; "
             "right damper = statistic above the bank's margin and the failed damper ranked "
             "first; exact 95 % intervals.", "",
             "| bank | false alarms | right at 0 | at 0.2 | at 0.4 | severity MAE (right) |",
             "| --- | --- | --- | --- | --- | --- |"]
    verdicts = {}
    for bank in ("calibrated", "installed"):
        stat = np.concatenate([r[bank]["statistic"] for r in rows])
        margin = np.concatenate([[r[bank]["margin"]] * len(r["failed"]) for r in rows])
        best = np.concatenate([r[bank]["best"] for r in rows])
        sev = np.concatenate([r[bank]["severity"] for r in rows])
        alarm = stat > margin
        right = alarm & (best == failed)
        verdicts[bank] = right
        cells = [_interval(int(alarm[healthy].sum()), int(healthy.sum()))]
        for lv in LEVELS:
            sel = ~healthy & np.isclose(level, lv)
            cells.append(_interval(int(right[sel].sum()), int(sel.sum())))
        ok = right & ~healthy
        cells.append(f"{np.mean(np.abs(sev[ok] - level[ok])):.3f}" if ok.any() else "-")
        lines.append(f"| {bank} | " + " | ".join(cells) + " |")
    lines += ["", "By true speed:", "", "| level | speeds | records | calibrated | installed |",
              "| --- | --- | --- | --- | --- |"]
    for lv in LEVELS:
        for name, lo, hi in (("below 75 km/h", 0.0, 75.0), ("75 km/h and above", 75.0, 1e9)):
            sel = ~healthy & np.isclose(level, lv) & (speed >= lo) & (speed < hi)
            lines.append(f"| {lv:g} | {name} | {int(sel.sum())} | "
                         f"{int(verdicts['calibrated'][sel].sum())} | "
                         f"{int(verdicts['installed'][sel].sum())} |")
    lines += ["", "Identification (identified / truth - 1, over the bogies), and the margin:", "",
              "| parameter | mean abs | largest abs | Table 1 / truth - 1, mean abs |",
              "| --- | --- | --- | --- |"]
    nominal = BogieParameters().to_dict()
    for name in ("c_b", "k_b", "m_b", "J_btheta"):
        err = np.array([r["identified"][name] / r["truth"][name] - 1 for r in rows])
        off = np.array([nominal[name] / r["truth"][name] - 1 for r in rows])
        lines.append(f"| {name} | {np.mean(np.abs(err)):.4f} | {np.max(np.abs(err)):.4f} | "
                     f"{np.mean(np.abs(off)):.4f} |")
    raised = sum(r["margin"] > r["table_margin"] + 1e-12 for r in rows)

    def cpu(bank: str) -> float:  # bogies 2821-2822 were stored with the total
        return float(np.mean([r[bank].get("cpu_seconds_per_record",
                                          r[bank].get("cpu_seconds", 0.0) / len(r["failed"]))
                              for r in rows]))

    lines += ["", f"Margins: the table's {rows[0]['table_margin']:.4f} kept on "
              f"{len(rows) - raised} bogies, raised by the bogie's own runs on {raised} "
              f"(largest {max(r['margin'] for r in rows):.4f}).",
              f"CPU per test record: calibrated {cpu('calibrated'):.2f} s, installed "
              f"{cpu('installed'):.2f} s; calibration "
              f"{np.mean([r['seconds_identify'] + r['seconds_calibrate'] for r in rows]):.0f} s "
              "per bogie (wall, 30 runs)."]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
