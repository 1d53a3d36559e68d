"""What would the grid-centred healthy fit buy at 0.8 of c_b once the margin is set again?
A probe on the four corners, on records already seen; not an evaluation.

``grid_centred_probe.py`` ran the bank at 27 centres of c_b, k_b and m_b
(:class:`grid_centred_probe.GridCentred`) on 18 records.  Run only where it matters,
on records whose default statistic is above ``LOW`` (the grid moved the probed faults by
at most 0.04 and the healthy records down, except one far below the margin), it needs
scoring only near the margin:

``pool``/``pool2``  the 640 healthy calibration records (seeds 800, 801, 810, 811): those
                    above ``LOW`` by the default (38), from which ``--report`` sets the
                    margin again (``pool_margin``; the others keep their default values,
                    which the grid would lower: a conservative margin);
``level08_2796``    the 96 records at 0.8 of c_b of seed 2796: those with a default
                    statistic in (``LOW``, ``HIGH``]; above ``HIGH`` a record counts as
                    found with its default verdict, below ``LOW`` as missed.

The grid costs about 40 s a record here (27 bank passes), so only seed 2796 was run.
``--points`` scores another corner set (all five: outputs prefixed with its points).

Usage::

    nice -n 10 python analysis/grid_centred_pool.py --records pool
    python analysis/grid_centred_pool.py --report
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corner_settings import FAULTS, pool_rows, records, scored_rows
from grid_centred_probe import GridCentred

from damperwatch.detectors.point_margins import pool_margin

OUT = Path("analysis/output/grid_centred_pool")
LOW, HIGH = -0.02, 0.1
TAG = "B11+B12+B21+B22"
#: The 27-centre grid's margins (its pool under the rule), which the tables of this and
#: the held-out scripts replay; the default since the refining passes were adopted
#: decides on ``point_margins.GRID_POINT_SET_MARGINS`` (``grid_jb.py``).
GRID27_MARGINS: dict[tuple[str, ...], float] = {
    ("B11", "B12", "B21", "B22"): 0.0101, ("B", "B11", "B12", "B21", "B22"): 0.0134}
#: Healthy record sets whose false alarms ``--report`` counts at both margins, where scored.
HEALTHY = ("healthy300_2798", "row-mismatch-10-2795", "row-beyond--mismatch-15-2799",
           "row-beyond--tolerances-10-2799")


def default_rows(which: str, tag: str = TAG) -> dict[int, dict]:
    """The default's stored rows of a record set by record id (lead, se, stat, best), for
    the point set ``tag`` (names joined by "+")."""
    if which == "pool":
        return dict(enumerate(pool_rows(tag.replace("+", ","))[:320]))
    return {r["id"]: r for r in scored_rows(tag, "profiled", which)}


def grid_path(name: str, tag: str = TAG) -> Path:
    """Where the grid's rows of a record set are stored (the four corners unprefixed)."""
    return OUT / (f"{name}.json" if tag == TAG else f"{tag}_{name}.json")


def _both(name: str, tag: str = TAG) -> tuple[dict[int, dict], dict[int, dict]]:
    """A record set's default rows and its grid-scored rows, by record id."""
    grid = json.loads(grid_path(name, tag).read_text())["records"]
    return default_rows(name, tag), {r["id"]: r for r in grid}


def pool_margins(tag: str = TAG) -> tuple[float, float, np.ndarray, np.ndarray]:
    """The pool's margin by default and under the grid's rule (grid-scored above ``LOW``,
    the default elsewhere), and both statistics, shape (640,)."""
    old, new = [], []
    for which in ("pool", "pool2"):
        base, grid = _both(which, tag)
        old += [r["stat"] for r in base.values()]
        new += [grid.get(i, r)["stat"] for i, r in base.items()]
    old, new = np.array(old), np.array(new)
    return pool_margin(old), pool_margin(new), old, new


def run(which: str, cache: Path, points: tuple[str, ...] = tuple(TAG.split("+")),
        **row) -> None:
    """Grid-score the records of ``which`` (``row:NAME`` with ``seed``, ``n_healthy`` and
    ``n_per_cell``: a ``stress_table.py`` row) that the default puts near the margin."""
    name = which
    if which.startswith("row:"):
        slug = "".join(c if c.isalnum() else "-" for c in which[4:]).strip("-")
        name = f"row-{slug}-{row['seed']}"
    tag = "+".join(points)
    base = default_rows(name, tag)
    want = {i for i, r in base.items()
            if r["stat"] > LOW and (r["failed"] == "none" or r["stat"] <= HIGH)}
    det = GridCentred(points=points, margin=0.0).fit(None)
    out = []
    for i, rec in records(which, cache, 0, 1, **row):
        if i not in want:
            continue
        prof = det._scan([rec])
        lead, se = det._lead_and_se(prof)
        cls = det._class_ll(prof.ll)
        out.append({"id": i, "lead": float(lead[0]), "se": float(se[0]),
                    "stat": float(lead[0] - 3 * se[0]),
                    "best": FAULTS[int(np.argmax(cls[0, 1:]))],
                    "failed": rec.metadata["labels"]["failed"]})
        print(json.dumps(out[-1]), flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    grid_path(name, tag).write_text(json.dumps({"records_set": which, "low": LOW,
                                                   "high": HIGH, "records": out}))


def report() -> str:
    lines = []
    for tag in (TAG, "B+" + TAG):
        if not grid_path("pool2", tag).exists():
            continue
        m_old, m_new, old, new = pool_margins(tag)
        lines.append(f"{tag} pool of {new.size}: margin {m_old:.4f} (default) -> {m_new:.4f} "
                     f"(grid where the default is above {LOW}); largest "
                     f"{np.sort(old)[-3:][::-1].round(4)} -> {np.sort(new)[-3:][::-1].round(4)}")
    m_old, m_new, _, _ = pool_margins(TAG)
    base, grid = _both("level08_2796")
    right_old = sum(r["stat"] > m_old and r["best"] == r["failed"] for r in base.values())
    right_new = sum(g["stat"] > m_new and g["best"] == g["failed"]
                    for g in (grid.get(i, r) for i, r in base.items()))
    lines.append(f"level08_2796: right at 0.8 {right_old}/{len(base)} (default) -> "
                 f"{right_new}/{len(base)} (grid, margin {m_new:.4f}; {len(grid)} rescored)")
    for name in HEALTHY:
        if not (OUT / f"{name}.json").exists():
            continue
        base, grid = _both(name)
        h = {i: r for i, r in base.items() if r["failed"] == "none"}
        fa_old = sum(r["stat"] > m_old for r in h.values())
        fa_new = sum(grid.get(i, r)["stat"] > m_new for i, r in h.items())
        lines.append(f"{name}: false alarms {fa_old}/{len(h)} (default, {m_old:.4f}) -> "
                     f"{fa_new}/{len(h)} (grid, {m_new:.4f}; {len(grid)} rescored)")
    return "\n".join(lines)


def record_set_cli(doc: str, argv: list[str] | None) -> tuple[argparse.Namespace, dict]:
    """The command line of the gated-record scripts (this one, ``grid_jb.py``): the parsed
    arguments and, for ``row:NAME``, that row's ``records`` keywords."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--records", default="pool")
    ap.add_argument("--points", default=TAG.replace("+", ","))
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--seed", type=int, default=0, help="with row:NAME")
    ap.add_argument("--n-healthy", type=int, default=50, help="with row:NAME")
    ap.add_argument("--n-per-cell", type=int, default=0, help="with row:NAME")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    row = {}
    if args.records.startswith("row:"):
        row = {"seed": args.seed, "n_healthy": args.n_healthy, "n_per_cell": args.n_per_cell}
    return args, row


def main(argv: list[str] | None = None) -> int:
    args, row = record_set_cli(__doc__, argv)
    if args.report:
        print(report())
        return 0
    run(args.records, Path(args.cache), tuple(args.points.split(",")), **row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
