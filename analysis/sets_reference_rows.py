"""Item 2 on the reference rows: the singles, triples and quads (``protocol4.md``).

The 19 point sets that are neither pairs nor the two grid sets, at their installed
defaults (``KalmanDetector(points)``, the set's own margin and settings), on the 60 healthy
records of each of the nine reference rows of seed 2795 and then, held out, of seed 2813
(``analysis/output/sets_reference_rows/protocol4.md``, written before either was scored).

Usage::

    nice python analysis/sets_reference_rows.py --part 0/2           # seed 2795
    python analysis/sets_reference_rows.py --report
    python analysis/sets_reference_rows.py --install                 # step 2
    nice python analysis/sets_reference_rows.py --seed 2813 --part 0/2
    nice python analysis/sets_reference_rows.py --seed 2813 --pairs  # step 4
    python analysis/sets_reference_rows.py --report4 [--replay2740]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from b11b12_settings import REFERENCE_ROWS
from pairs_reference_rows import OUT as PAIRS_OUT
from pairs_reference_rows import install_raised, load_scored, raised_margins, run

OUT = Path("analysis/output/sets_reference_rows")
POINTS = ("B", "B11", "B12", "B21", "B22")
#: 5 singles, 10 triples and the 4 quads with B (the four corners decide with the grid).
SETS = [s for n in (1, 3, 4) for s in itertools.combinations(POINTS, n)
        if s != ("B11", "B12", "B21", "B22")]
#: Protocol3 left these pairs' margins unchanged (step 4: scored on seed 2813 to report).
UNCHANGED_PAIRS = [("B", "B11"), ("B11", "B21"), ("B11", "B22"), ("B12", "B21"),
                   ("B21", "B22")]
LIMIT = 5  # false alarms in 540 above which a set's margin is set again (step 2)


def new_margins() -> dict[str, tuple[float, float]]:
    """Step 2: (installed, new) margin of every set scored, new = installed at <= ``LIMIT``."""
    return raised_margins(SETS, OUT, LIMIT, keep=True)


def _bound(k: int, n: int) -> str:
    return f"{binomtest(k, n).proportion_ci(method='exact').high:.1%}" if n else "-"


def report() -> str:
    """Markdown: every set on seed 2795's rows (step 1) and, where scored, seed 2813's."""
    lines = ["| points | margin installed -> new | false alarms on 2795's rows, per row | "
             "2795 total at installed -> new | 2813 at installed / new (exact 95 % upper "
             "bound) |", "| --- | --- | --- | --- | --- |"]
    for key, (old, new) in new_margins().items():
        _, ref = load_scored(OUT / f"{key}.json")
        per = [int((row > old).sum()) for row in np.split(ref, len(REFERENCE_ROWS))]
        held = OUT / f"{key}_2813.json"
        if held.exists():
            _, h = load_scored(held)
            k_old, k_new = int((h > old).sum()), int((h > new).sum())
            cell = f"{k_old}/{h.size} / **{k_new}/{h.size}** ({_bound(k_new, h.size)})"
        else:
            cell = "not scored"
        lines.append(f"| {key} | {old:.4f} -> {new:.4f} | {' '.join(map(str, per))} | "
                     f"{(ref > old).sum()}/{ref.size} -> {(ref > new).sum()}/{ref.size} | "
                     f"{cell} |")
    return "\n".join(lines)


def report_pairs() -> str:
    """Markdown: step 4, the pairs protocol3 left unchanged, on both seeds' rows."""
    lines = ["| points | margin | false alarms on 2795's rows | on 2813's rows (exact 95 % "
             "upper bound) |", "| --- | --- | --- | --- |"]
    for points in UNCHANGED_PAIRS:
        key = ",".join(points)
        m, ref = load_scored(PAIRS_OUT / f"{key}.json")
        held = PAIRS_OUT / f"{key}_2813.json"
        if not held.exists():
            continue
        m2, h = load_scored(held)
        k = int((h > m2).sum())
        lines.append(f"| {key} | {m2:.4f} | {(ref > m).sum()}/{ref.size} | {k}/{h.size} "
                     f"({_bound(k, h.size)}) |")
    return "\n".join(lines)


def replay2740() -> str:
    """Markdown: step 5, detection at every raised margin on seed 2740's stored statistics."""
    base = Path("analysis/output/point_margins_heldout2740")
    lines = ["| points | margin | right at 0 / 0.2 / 0.4 / 0.6 / 0.8 (16 each), seed 2740 | "
             "false alarms, 100 healthy |", "| --- | --- | --- | --- |"]
    for key, (old, new) in new_margins().items():
        if new == old:
            continue
        d = json.loads((base / f"{key}.json").read_text())
        for m in (old, new):
            right = [sum(r["stat"] > m and r["best"] == r["failed"] for r in d["heldout_faulty"]
                         if r["level"] == lv) for lv in (0.0, 0.2, 0.4, 0.6, 0.8)]
            fa, n_h = sum(x > m for x in d["heldout_healthy"]), len(d["heldout_healthy"])
            lines.append(f"| {key} | {m:.4f} | {' / '.join(map(str, right))} | {fa}/{n_h} |")
    return "\n".join(lines)


def install() -> None:
    """Step 2: seed 2795's 540 join the pool of every set whose margin rises
    (``point_margins.POOL_DIR / "seed2795_sets.json"``)."""
    install_raised(new_margins(), OUT, "seed2795_sets.json")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="0/1", help="K/N: every N-th set from the K-th")
    ap.add_argument("--seed", type=int, default=2795, choices=(2795, 2813))
    ap.add_argument("--pairs", action="store_true", help="step 4 (seed 2813)")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--report4", action="store_true", help="step 4's table")
    ap.add_argument("--replay2740", action="store_true")
    ap.add_argument("--install", action="store_true")
    args = ap.parse_args(argv)
    if args.report:
        print(report())
    elif args.report4:
        print(report_pairs())
    elif args.replay2740:
        print(replay2740())
    elif args.install:
        install()
    elif args.pairs:
        run(UNCHANGED_PAIRS, Path(args.cache), 2813, PAIRS_OUT)
    else:
        k, n = (int(x) for x in args.part.split("/"))
        run(SETS[k::n], Path(args.cache), args.seed, OUT)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
