"""Item 2 on the reference rows: every pair's installed default on the healthy records of
seed 2795's nine reference stress rows.

The per-set false alarms of ``point_sets_fa.py`` are on widened records only; B11,B12,
scored on these rows after its first adoption, raised 10/540 there where it had held 0/300
widened (``analysis/output/b11b12/rows_report.md``).  This scores the other nine pairs the
same way (B11,B12 is in ``analysis/output/b11b12``): ``KalmanDetector(points)``
at its defaults, the set's own margin and settings, on the 60 healthy records of each row
(mismatch 0 / 5 / 10 %, no cross-level, speed error 3 / 5 %, 100 Hz, 500 m, 5 km).
Nothing is set on these records.

Usage::

    nice python analysis/pairs_reference_rows.py --part 0/2
    python analysis/pairs_reference_rows.py --report
    nice python analysis/pairs_reference_rows.py --heldout B+B12,B+B21   # protocol3.md
    python analysis/pairs_reference_rows.py --report3 [--install]
    nice python analysis/pairs_reference_rows.py --beyond        # seed 2809, report only
    python analysis/pairs_reference_rows.py --beyond-report
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import binomtest
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from b11b12_settings import BEYOND_ROWS, REFERENCE_ROWS, records

from damperwatch.atomic import atomic_output
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import pool_margin

OUT = Path("analysis/output/pairs_reference_rows")
#: Every pair but B11,B12 (scored by ``b11b12_settings.py`` under both its settings).
PAIRS = [p for p in itertools.combinations(("B", "B11", "B12", "B21", "B22"), 2)
         if p != ("B11", "B12")]


def run(pairs: list[tuple[str, ...]], cache: Path, seed: int = 2795, out_dir: Path = OUT,
        rows: tuple[str, ...] = REFERENCE_ROWS) -> None:
    """Each set's installed default on the healthy records of ``seed``'s ``rows``:
    ``out_dir / "P.json"`` for seed 2795, ``out_dir / "P_SEED.json"`` (``protocol3.md``;
    seed 2809: the beyond rows) otherwise."""
    healthy = {name: [r for r in records(f"row:{name}@{seed}", cache)
                      if r.metadata["labels"]["failed"] == "none"] for name in rows}
    out_dir.mkdir(parents=True, exist_ok=True)
    for points in pairs:
        det = KalmanDetector(points=points).fit(None)
        with threadpool_limits(limits=1, user_api="blas"):
            out = {name: det.decision_statistic(recs).tolist() for name, recs in healthy.items()}
        key = ",".join(points)
        name = f"{key}.json" if seed == 2795 else f"{key}_{seed}.json"
        with atomic_output(out_dir / name) as tmp:
            tmp.write_text(json.dumps({"margin": det.margin_, "statistic": out}))
        print(key, sum(x > det.margin_ for v in out.values() for x in v), flush=True)


def load_scored(path: Path) -> tuple[float, np.ndarray]:
    """A file of :func:`run` on the reference rows: the margin installed when it was scored
    and every healthy statistic, the rows in ``REFERENCE_ROWS`` order (shape (540,))."""
    d = json.loads(path.read_text())
    return d["margin"], np.array([x for name in REFERENCE_ROWS for x in d["statistic"][name]])


def _stats(path: Path) -> np.ndarray:
    return load_scored(path)[1]


def raised_margins(sets: list[tuple[str, ...]], out_dir: Path = OUT, limit: int = 5,
                   keep: bool = False) -> dict[str, tuple[float, float]]:
    """(installed, new) margin of every set scored on seed 2795's rows in ``out_dir``: for a
    set above ``limit`` of the 540, the larger of the installed margin and ``pool_margin``
    of its pool with the 540 added (``protocol3.md``, ``protocol4.md``); the others only
    with ``keep``, as (installed, installed)."""
    from point_margins import round_pool

    out = {}
    for points in sets:
        key = ",".join(points)
        path = out_dir / f"{key}.json"
        if not path.exists():
            continue
        old, ref = load_scored(path)  # the margin installed when scored, before this
        if (ref > old).sum() <= limit:
            if keep:
                out[key] = (old, old)
            continue
        stat, seeds = round_pool(key)  # after --install it holds seed 2795 itself
        pool = stat[np.array(seeds) != 2795] if len(seeds) else stat
        out[key] = (old, max(old, pool_margin(np.concatenate([pool, ref]))))
    return out


def new_margins() -> dict[str, tuple[float, float]]:
    """``protocol3.md``: (installed, new) margin of every pair above 5/540 on seed 2795."""
    return raised_margins(PAIRS)


def report3() -> str:
    """Markdown: ``protocol3.md``'s pairs on seed 2813 at the installed and the new margin."""
    lines = ["| points | margin installed -> new | false alarms on 2795's rows | on 2813's rows "
             "(exact 95 % upper bound), installed / new |", "| --- | --- | --- | --- |"]
    for key, (old, new) in new_margins().items():
        ref = _stats(OUT / f"{key}.json")
        path = OUT / f"{key}_2813.json"
        held = _stats(path) if path.exists() else np.array([])
        k_old, k_new, n = int((held > old).sum()), int((held > new).sum()), held.size
        bound = binomtest(k_new, n).proportion_ci(method="exact").high if n else float("nan")
        lines.append(f"| {key} | {old:.4f} -> {new:.4f} | {(ref > old).sum()}/{ref.size} -> "
                     f"{(ref > new).sum()}/{ref.size} | {k_old}/{n} / **{k_new}/{n}** "
                     f"({bound:.1%}) |")
    return "\n".join(lines)


def replay2700() -> str:
    """Markdown: protocol3's pairs at the installed and the new margin on the stored
    statistics of seed 2700 (round pairs640: 16 per level, 200 healthy; used records)."""
    base = Path("analysis/output/pairs640_heldout2700")
    lines = ["| points | margin | right at 0 / 0.2 / 0.4 / 0.6 / 0.8 (16 each), seed 2700 | "
             "false alarms, 200 healthy |", "| --- | --- | --- | --- |"]
    for key, margins in new_margins().items():
        d = {k: v for k, v in json.loads((base / f"{key}_faulty.json").read_text())[
            "records"].items() if isinstance(v, list)}
        faulty = [dict(zip(d, t)) for t in zip(*d.values())]
        healthy = [x for part in ("healthy0", "healthy1") for x in json.loads(
            (base / f"{key}_{part}.json").read_text())["records"]["statistic"]]
        for m in margins:
            right = [sum(r["statistic"] > m and r["best"] == r["failed"] for r in faulty
                         if r["remaining"] == lv) for lv in (0.0, 0.2, 0.4, 0.6, 0.8)]
            lines.append(f"| {key} | {m:.4f} | {' / '.join(map(str, right))} | "
                         f"{sum(x > m for x in healthy)}/{len(healthy)} |")
    return "\n".join(lines)


def install_raised(margins: dict[str, tuple[float, float]], out_dir: Path, name: str) -> None:
    """The 540 records of seed 2795 join the pool in use of every set of ``margins`` whose
    margin rises (``point_margins.POOL_DIR / name``)."""
    from point_margins import POOL_DIR

    sets = {key: {"statistic": _stats(out_dir / f"{key}.json").tolist()}
            for key, (old, new) in margins.items() if new > old}
    with atomic_output(POOL_DIR / name) as tmp:
        tmp.write_text(json.dumps({"sets": sets, "seed": 2795, "rows": list(REFERENCE_ROWS),
                                   "n_records": 540}))


def install() -> None:
    """``protocol3.md``: seed 2795's 540 join the pool of every pair whose margin rises."""
    install_raised(new_margins(), OUT, "seed2795_pairs.json")


def beyond_report() -> str:
    """Markdown: every pair on the healthy records of seed 2809's ten beyond rows (report
    only; B11,B12 from ``analysis/output/b11b12``)."""
    lines = ["| points | margin | false alarms, 10 rows x 50 | per row (" +
             ", ".join(n.removeprefix("beyond: ") for n in BEYOND_ROWS) + ") |",
             "| --- | --- | --- | --- |"]
    for path in (OUT / f"{','.join(p)}_2809.json" for p in PAIRS):
        if not path.exists():
            continue
        d = json.loads(path.read_text())
        per = [sum(x > d["margin"] for x in d["statistic"][n]) for n in BEYOND_ROWS]
        n = sum(len(d["statistic"][r]) for r in BEYOND_ROWS)
        lines.append(f"| {path.stem.removesuffix('_2809')} | {d['margin']:.4f} | "
                     f"{sum(per)}/{n} | {' '.join(map(str, per))} |")
    return "\n".join(lines)


def report() -> str:
    lines = ["| points | margin | false alarms, 9 rows x 60 (exact 95 % upper bound) | per row |",
             "| --- | --- | --- | --- |"]
    for path in (OUT / f"{','.join(p)}.json" for p in PAIRS):
        if not path.exists():
            continue
        d = json.loads(path.read_text())
        per = [sum(x > d["margin"] for x in d["statistic"][n]) for n in REFERENCE_ROWS]
        n = sum(len(d["statistic"][r]) for r in REFERENCE_ROWS)
        k = sum(per)
        lines.append(f"| {path.stem} | {d['margin']:.4f} | {k}/{n} "
                     f"({binomtest(k, n).proportion_ci(method='exact').high:.1%}) | "
                     f"{' '.join(map(str, per))} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="0/1")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--heldout", default="", help="protocol3: pairs to score on seed 2813, "
                    "e.g. B+B12,B+B21")
    ap.add_argument("--report3", action="store_true")
    ap.add_argument("--install", action="store_true")
    ap.add_argument("--replay2700", action="store_true")
    ap.add_argument("--beyond", action="store_true", help="score every pair on seed 2809's "
                    "beyond rows (report only)")
    ap.add_argument("--beyond-report", action="store_true")
    args = ap.parse_args(argv)
    if args.report:
        print(report())
        return 0
    if args.report3:
        print(report3())
        return 0
    if args.replay2700:
        print(replay2700())
        return 0
    if args.install:
        install()
        return 0
    if args.beyond_report:
        print(beyond_report())
        return 0
    if args.beyond:
        k, n = (int(x) for x in args.part.split("/"))
        run(PAIRS[k::n], Path(args.cache), 2809, OUT, BEYOND_ROWS)
        return 0
    if args.heldout:
        run([tuple(p.split("+")) for p in args.heldout.split(",")], Path(args.cache), 2813)
        return 0
    k, n = (int(x) for x in args.part.split("/"))
    run(PAIRS[k::n], Path(args.cache))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
