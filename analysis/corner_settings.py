"""Do the rear pair's track settings shrink the healthy tail of the four corners and all five?

Round b2pair gave B21,B22 an order-8 low-pass at 3 m, a delay search within +/-3 % and
fault tracks (:mod:`damperwatch.detectors.point_settings`); its healthy pool's margin
fell from 0.0431 to 0.0082.  The four corners and all five points kept order 4, +/-5 %
and no fault tracks.  Their shortfall at 0.8 of c_b is worst below 81 km/h, where the
band limit (V / 3 m, 5.6-7.4 Hz at 60-80 km/h) lies between the frame's bounce and
pitch modes, the place where the order-4 low-pass misplaces most power.

This probe scores, under each step of ``STEPS``, with ``margin=0``:

``pool``    the 320 healthy calibration records of seeds 800 and 801 (the pool of the
            tabled four-corner and all-five margins), giving each step's
            :func:`~damperwatch.detectors.point_margins.pool_margin`;
``tune``    fresh tuning records, seed 2770: the widened hard conditions, every damper
            at 0.8 of c_b, 60-160 km/h, 12 per damper (48);
``slow``    the same at 60-81 km/h, seed 2771 (48);
``pool2``   the 320 healthy calibration records of seeds 810 and 811;
``heldout`` fresh, seed 2781: 200 healthy records of the widened hard conditions and 12
            per damper at 0.4 and at 0.8 of c_b (96), scored once the speed margins
            (``analysis/speed_margins.py``) were fixed;
``levels2790``, ``level08_SEED`` fresh too: 12 per damper at 0, 0.2 and 0.6 of c_b
            (seed 2790) and 24 per damper at 0.8 (seeds 2791, 2792, 2796, 2797), the
            widened conditions;
``healthyN_SEED`` N healthy records of the widened conditions on SEED (fresh: 2798);
``row:NAME`` a row of ``stress_table.py`` (``--seed``, ``--n-healthy``,
            ``--n-per-cell``): the ``beyond`` rows on seed 2780 for false alarms.

Seeds 2770 and 2771 were never used before; they are tuning seeds from now on.  Each
record's statistic, lead, standard error and best fault are stored, so any margin is
applied offline (``--report``).

Usage::

    nice -n 10 python analysis/corner_settings.py --points B11,B12,B21,B22 --step lp8 \
        --records pool
    python analysis/corner_settings.py --report
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from axle_pair_settings import STEPS as AXLE_PAIR_STEPS
from stress_table import load_records, row_specs

from damperwatch.datasets.conditions import widened_specs
from damperwatch.datasets.spec import Range
from damperwatch.detectors.base import FAULT_LABELS
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import pool_margin

#: KalmanDetector track settings per step: the rear pair's steps (``base``: the defaults of
#: three or more points before this round), then this probe's own.
STEPS: dict[str, dict] = {
    **AXLE_PAIR_STEPS,
    "profiled": {"lowpass_order": 4, "delay_range": 0.05, "fault_tracks": False,
                 "second_pass_delay": "profiled"},
}
OUT = Path("analysis/output/corner_settings")
LEVEL = 0.8
#: The fault classes, in the order of the detector's class scores after "none".
FAULTS = FAULT_LABELS


def records(which: str, cache: Path, part: int, parts: int, seed: int = 0,
            n_healthy: int = 0, n_per_cell: int = 0) -> list:
    """The records of ``which``, every ``parts``-th from ``part`` (``row:NAME``: that row
    of ``stress_table.py`` on ``seed``, ``n_healthy`` healthy records and ``n_per_cell``
    per damper and level)."""
    if which.startswith("row:"):
        specs = row_specs(which[4:], n_healthy, n_per_cell, seed)
        recs = load_records([sp for sp in specs if sp.n_records > 0], cache, 1)
    elif which == "pool":
        recs = (load_records(widened_specs(160, 0, 800), cache, 1)
                + load_records(widened_specs(160, 0, 801), cache, 1))
    elif which == "pool2":
        recs = (load_records(widened_specs(160, 0, 810), cache, 1)
                + load_records(widened_specs(160, 0, 811), cache, 1))
    elif which == "levels2790":
        recs = load_records(widened_specs(0, 12, 2790, levels=(0.0, 0.2, 0.6)), cache, 1)
    elif which.startswith("level08_"):  # 24 per damper at 0.8 of c_b on that seed
        recs = load_records(widened_specs(0, 24, int(which[8:]), levels=(LEVEL,)), cache, 1)
    elif which.startswith("healthy"):  # healthyN_SEED: N healthy records on SEED
        n, seed = which[7:].split("_")
        recs = load_records(widened_specs(int(n), 0, int(seed)), cache, 1)
    elif which == "heldout":
        recs = load_records(widened_specs(200, 12, 2781, levels=(0.4, LEVEL)), cache, 1)
    elif which == "tune":
        recs = load_records(widened_specs(0, 12, 2770, levels=(LEVEL,)), cache, 1)
    else:
        recs = load_records(widened_specs(0, 12, 2771, speeds=Range(60.0, 81.0),
                                          levels=(LEVEL,)), cache, 1)
    return list(enumerate(recs))[part::parts]


def run(points: tuple[str, ...], step: str, which: str, out: Path, cache: Path,
        part: int, parts: int, **row) -> None:
    # Every step is the bank without the healthy grid (which grid_centred_pool.py runs on
    # the records these rows put in its gate).
    det = KalmanDetector(points=points, margin=0.0, healthy_grid=False,
                         **STEPS[step]).fit(None)
    rows = []
    start = time.perf_counter()
    for i, rec in records(which, cache, part, parts, **row):
        prof = det._scan([rec])
        lead, se = det._lead_and_se(prof)
        cls = det._class_ll(prof.ll)
        lab = rec.metadata["labels"]
        remaining = float(det._severity(prof, [lab["failed"]])[0])
        best = FAULTS[int(np.argmax(cls[0, 1:]))]
        rows.append({"id": i, "stat": float(lead[0] - det.gap_sigmas * se[0]),
                     "lead": float(lead[0]), "se": float(se[0]),
                     "best": best, "remaining_best": float(det._severity(prof, [best])[0]),
                     "failed": lab["failed"], "level": lab["level"],
                     "speed_kmh": float(rec.speed_kmh), "fs": float(rec.fs),
                     "n_samples": int(rec.n_samples), "track": prof.track[0].tolist(),
                     "remaining_true_damper": remaining})
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"points": list(points), "step": step,
                               "settings": STEPS[step], "records_set": which,
                               "part": part, "parts": parts, **row,
                               "seconds": time.perf_counter() - start, "records": rows}))


def scored_rows(points: str, step: str, which: str) -> list[dict]:
    """The stored rows of one scoring (``points`` joined by "+"), all its parts."""
    rows = []
    name = f"{points}_{step}_{which}"
    for path in sorted([*OUT.glob(f"{name}.json"), *OUT.glob(f"{name}_part*.json")]):
        rows += json.loads(path.read_text())["records"]
    return rows


def pool_rows(points: str) -> list[dict]:
    """The 640 healthy calibration records of a corner set (``points`` comma-separated),
    in record order, as rows with ``lead``, ``se``, ``stat`` (at three standard errors),
    ``speed_kmh`` and ``failed``: seeds 800 and 801 from the earlier probe that scored
    them with the profiled second-pass delay (``point_margins_profiled_delay``, speeds
    from the table's pools in ``point_margins_2pass``), seeds 810 and 811 from this
    script's ``pool2`` scoring."""
    rows = []
    for seed in (800, 801):
        d = json.loads((OUT.parent / "point_margins_profiled_delay" / f"seed{seed}.json")
                       .read_text())["sets"][points]
        speeds = json.loads((OUT.parent / "point_margins_2pass" /
                             f"corners_profiled_seed{seed}.json").read_text()
                            )["sets"][points]["speed_kmh"]
        rows += [{"lead": a, "se": b, "stat": a - 3 * b, "speed_kmh": v, "failed": "none"}
                 for a, b, v in zip(d["lead"], d["se"], speeds)]
    tag = points.replace(",", "+")
    return rows + sorted(scored_rows(tag, "profiled", "pool2"), key=lambda r: r["id"])


def report() -> str:
    """Markdown: per point set and step, the pool's margin and largest values, and the
    right damper at 0.8 of c_b (tuning seeds) at that margin, by speed band."""
    lines = ["| points | step | pool (records) | margin | largest 3 | right at 0.8, "
             "60-160 km/h | 60-81 km/h | missed, wrong (60-160; 60-81) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for points in ("B11+B12+B21+B22", "B+B11+B12+B21+B22"):
        for step in STEPS:
            pool = scored_rows(points, step, "pool")
            if not pool:
                continue
            stat = np.array([r["stat"] for r in pool])
            margin = pool_margin(stat)
            cells, errs = [], []
            for which in ("tune", "slow"):
                rs = scored_rows(points, step, which)
                right = sum(r["stat"] > margin and r["best"] == r["failed"] for r in rs)
                missed = sum(r["stat"] <= margin for r in rs)
                cells.append(f"{right}/{len(rs)}" if rs else "-")
                errs.append(f"{missed}, {len(rs) - right - missed}" if rs else "-")
            top = ", ".join(f"{x:.4f}" for x in np.sort(stat)[-3:][::-1])
            lines.append(f"| {points.replace('+', ',')} | {step} | {stat.size} | "
                         f"{margin:.4f} | {top} | {cells[0]} | {cells[1]} | "
                         f"{errs[0]}; {errs[1]} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default="B11,B12,B21,B22")
    ap.add_argument("--step", choices=tuple(STEPS), default="lp8")
    ap.add_argument("--records", default="pool",
                    help="pool, pool2, tune, slow, heldout, levels2790, level08_SEED, "
                         "healthyN_SEED, or row:NAME (a stress_table.py row)")
    ap.add_argument("--seed", type=int, default=0, help="with row:NAME")
    ap.add_argument("--n-healthy", type=int, default=50, help="with row:NAME")
    ap.add_argument("--n-per-cell", type=int, default=0, help="with row:NAME")
    ap.add_argument("--part", type=int, default=0)
    ap.add_argument("--parts", type=int, default=1)
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    if args.report:
        print(report())
        return 0
    points = tuple(args.points.split(","))
    which, row = args.records, {}
    if which.startswith("row:"):
        row = {"seed": args.seed, "n_healthy": args.n_healthy, "n_per_cell": args.n_per_cell}
        slug = "".join(c if c.isalnum() else "-" for c in which[4:]).strip("-")
        name = f"{'+'.join(points)}_{args.step}_row-{slug}-{args.seed}"
    else:
        name = f"{'+'.join(points)}_{args.step}_{which}"
    if args.parts > 1:
        name += f"_part{args.part}"
    run(points, args.step, which, OUT / f"{name}.json", Path(args.cache),
        args.part, args.parts, **row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
