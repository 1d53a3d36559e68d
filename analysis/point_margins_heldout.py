"""Per point set: the decision statistic on calibration and on held-out records, to apply
:func:`~damperwatch.detectors.point_margins.pool_margin` and measure what it holds.

Calibration: the set's pool of healthy records of the widened hard conditions
(``point_margins.calibration_pool``: seed 800, and 801, 810, 811 where stored; the first
round scored seed 801 here, ``--n-extra 320``).  Held out: the "widened" row of
``stress_table.py`` at ``--seed`` (its records are drawn with seed + 1): 1000 gave seed
1001 (100 healthy records, 16 per damper level; looked at while the rule was chosen),
``--seed 1299 --n-healthy 200`` the final evaluation on seed 1300 (200 healthy, 16 per
level), never used to set or choose anything.  For every record the statistic at zero
margin and the best fault are stored, so the right-damper rate and the false alarms at
any margin follow offline (``--report``, ``--compare REV`` for the margins tabled at a
git revision, ``--pool`` for margins from the pools as stored now).  ``--row`` takes
another stress-table row (the widened row's seed + 1 rule is that row's alone), e.g.
``--row "beyond: mismatch 15 %" --seed 1100 --n-healthy 120 --n-per-cell 2``, the
records of ``stress_beyond_pairs_mismatch15.json``.

The relinearised round (two passes of the bank, mismatch 10 %, track not repeating):
``--n-extra 0`` takes the pools of ``point_margins.POOL_DIR``, and held out on seed 2100
(``--seed 2099 --out analysis/output/point_margins_2pass_heldout``).

Usage::

    nice python analysis/point_margins_heldout.py --sets pairs,default [--part 0/2]
    nice python analysis/point_margins_heldout.py --seed 1299 --n-healthy 200 --n-extra 0 \
        --sets B12+B21,B+B12 --out analysis/output/point_margins_1300
    python analysis/point_margins_heldout.py --report [--out DIR] [--compare 4c302f8] [--pool]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from point_margins import point_sets, round_pool
from stress_table import load_records, row_specs

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import pool_margin

OUT = Path("analysis/output/point_margins_heldout")
FAULTS = np.array(["11", "12", "21", "22"])


def first_statistics() -> dict:
    """Seed 800's statistic per set: ``point_margins.json`` and any ``--part`` files of
    ``point_margins.py`` beside it (those written later win)."""
    out_dir = Path("analysis/output")
    main = out_dir / "point_margins.json"
    sets = json.loads(main.read_text())["sets"] if main.exists() else {}
    for part in sorted(out_dir.glob("point_margins_part*.json")):
        sets.update(json.loads(part.read_text())["sets"])
    return sets


def _stats(det, records):
    prof = det._scan(records)
    cls = det._class_ll(prof.ll)
    return det._statistic(prof), FAULTS[np.argmax(cls[:, 1:], axis=1)]


def run(args) -> None:
    cache = Path(args.cache)
    extra = load_records(widened_specs(args.n_extra, 0, 801), cache, 1) if args.n_extra else []
    held = load_records(row_specs(args.row, args.n_healthy, args.n_per_cell, args.seed),
                        cache, 1)
    held_h = [r for r in held if r.metadata["labels"]["failed"] == "none"]
    held_f = [r for r in held if r.metadata["labels"]["failed"] != "none"]
    first = first_statistics()
    k, n = (int(x) for x in args.part.split("/"))
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    for i, points in enumerate(point_sets(args.sets)):
        if i % n != k:
            continue
        key = ",".join(points)
        path = out_dir / f"{key}.json"
        if path.exists():
            continue
        t0 = time.perf_counter()
        det = KalmanDetector(points=points, margin=0.0).fit(None)
        if extra and key not in first:
            raise SystemExit(f"{key}: no seed-800 statistic in analysis/output/point_margins*.json;"
                             f" run point_margins.py --sets {key.replace(',', '+')} first")
        if extra:  # seed 800 and the 801 records scored here (the first round of pairs)
            cal, seeds = list(first[key]["statistic"]), [800] * len(first[key]["statistic"])
            more = _stats(det, extra)[0].tolist()
            cal, seeds = cal + more, seeds + [801] * len(more)
        else:  # --n-extra 0: the set's whole pool of the round in use, as stored
            pool, seeds = round_pool(key)
            cal = pool.tolist()
        sh, _ = _stats(det, held_h)
        sf, best = _stats(det, held_f)
        out = {"points": key, "calibration": cal, "calibration_seeds": sorted(set(seeds)),
               "heldout_row": args.row,
               "heldout_seed": args.seed + 1 if args.row == "widened" else args.seed,
               "heldout_healthy": sh.tolist(),
               "heldout_faulty": [{"stat": float(s), "best": str(b),
                                   "failed": r.metadata["labels"]["failed"],
                                   "level": r.metadata["labels"]["level"]}
                                  for s, b, r in zip(sf, best, held_f)],
               "seconds": time.perf_counter() - t0}
        tmp = path.with_suffix(".part")
        tmp.write_text(json.dumps(out))
        tmp.replace(path)
        print(f"{key}: {time.perf_counter() - t0:.0f} s", flush=True)


def tabled_margins(rev: str) -> dict[str, float]:
    """``POINT_SET_MARGINS`` of git revision ``rev``, keyed like the JSON files."""
    import ast
    import subprocess

    src = subprocess.run(["git", "show", f"{rev}:damperwatch/detectors/point_margins.py"],
                         check=True, capture_output=True, text=True).stdout
    body = src[src.index("POINT_SET_MARGINS"):]
    body = body[body.index("{"):body.index("}") + 1]
    return {",".join(k): v for k, v in ast.literal_eval(body).items()}


def _cells(d: dict, margin: float) -> tuple[str, list[tuple[int, int]]]:
    h = np.array(d["heldout_healthy"])
    cells = []
    for level in (0.0, 0.2, 0.4, 0.6, 0.8):
        rs = [r for r in d["heldout_faulty"] if r["level"] == level]
        ok = sum(r["stat"] > margin and r["best"] == r["failed"] for r in rs)
        cells.append((round(100 * ok / len(rs)), len(rs)))
    return f"{(h > margin).sum()}/{h.size}", cells


def report(out_dir: Path = OUT, rate: float = 0.01, compare: str | None = None,
           pool: bool = False) -> str:
    """Markdown table: every set's margin (:func:`pool_margin` of the calibration stored
    with its held-out statistics, or with ``pool`` of its whole calibration pool as
    stored now), false alarms and right damper per level on the held-out records; with
    ``compare``, the same at the margins tabled at that git revision."""
    old = tabled_margins(compare) if compare else {}
    head = ("| points | calibration records (seeds) | margin | held-out false alarms | right "
            "damper % 0 / 0.2 / 0.4 / 0.6 / 0.8 (records per level) |")
    if compare:
        head += f" margin at {compare} | its false alarms | its right damper % |"
    rows = [head, "|" + " --- |" * (head.count("|") - 1)]
    for path in sorted(out_dir.glob("*.json"), key=lambda p: (p.stem.count(","), p.stem)):
        d = json.loads(path.read_text())
        if pool:
            cal, seeds = round_pool(d["points"])
            d["calibration"], d["calibration_seeds"] = cal.tolist(), sorted(set(seeds))
        margin = pool_margin(np.array(d["calibration"]), rate)
        fa, cells = _cells(d, margin)
        seeds = ", ".join(str(s) for s in d.get("calibration_seeds", []))
        row = (f"| {d['points']} | {len(d['calibration'])} ({seeds}) | {margin:.4f} | {fa} | "
               f"{' / '.join(str(c[0]) for c in cells)} ({cells[0][1]}) |")
        if compare:
            fa_o, cells_o = _cells(d, old[d["points"]])
            row += (f" {old[d['points']]:.4f} | {fa_o} | "
                    f"{' / '.join(str(c[0]) for c in cells_o)} |")
        rows.append(row)
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="default,pairs")
    ap.add_argument("--n-extra", type=int, default=320)
    ap.add_argument("--seed", type=int, default=1000,
                    help="stress-table seed of the held-out records (drawn with seed + 1)")
    ap.add_argument("--row", default="widened",
                    help="stress_table.py row of the held-out records (e.g. 'beyond: mismatch "
                         "15 %%', drawn with --seed itself)")
    ap.add_argument("--n-healthy", type=int, default=100)
    ap.add_argument("--n-per-cell", type=int, default=4, help="records per damper and level")
    ap.add_argument("--out", default=str(OUT), help="folder of the per-set JSON files")
    ap.add_argument("--part", default="0/1", help="K/N: every N-th set from the K-th")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--compare", help="with --report: also at the margins of this git revision")
    ap.add_argument("--pool", action="store_true",
                    help="with --report: margins from each set's whole calibration pool")
    args = ap.parse_args(argv)
    if args.report:
        print(report(Path(args.out), compare=args.compare, pool=args.pool))
        return 0
    run(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
