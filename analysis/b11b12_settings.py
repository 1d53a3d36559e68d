"""B11,B12 alone: its false alarms, and whether the axle-pair settings or a wider pool fix them.

The front pair kept the default settings and a margin of 0.0121 from its pool of 640
healthy records (seeds 800, 801, 810, 811), and then raised 2/200 false alarms held out on
seed 2600 and 5/300 on seed 2810 (``point_sets_fa.py``): 7/500, above the 1 % target.
The axle-pair settings of B21,B22 (order-8 low-pass, +/-3 % delay search, fault tracks;
``point_settings.AXLE_PAIR_SETTINGS``) isolate the front pair's dampers better but raised
3/200 on seed 2600 at their pool's margin (0.0032).  Both pools under-read the tail that
held-out records then showed.

Each record's statistic at zero margin and best fault are stored per settings
(``default`` or ``axle``), so any margin can be applied offline.  Records:

``pool``       the 640 calibration records (seeds 800, 801, 810, 811; 160 each);
``h2600``      the 200 healthy records of the widened row of seed 2600 (``row_specs``);
``h2810``      the 300 widened healthy records of seed 2810 (``point_sets_fa.py``);
``h2811``      300 fresh widened healthy records of seed 2811 (held out);
``f2812``      fresh, 8 per damper and level on seed 2812 (160 records, held out).

The protocol (``analysis/output/b11b12/protocol.md``) was written before ``h2811`` and
``f2812`` existed.

Usage::

    nice python analysis/b11b12_settings.py --settings axle --records pool --part 0/2
    python analysis/b11b12_settings.py --check
    python analysis/b11b12_settings.py --report
    python analysis/b11b12_settings.py --install   # done: the adopted pool in POOL_DIR
    python analysis/b11b12_settings.py --api-check > analysis/output/b11b12/api_check2.txt
    nice python analysis/b11b12_settings.py --settings axle --records "row:500 m@2795"
    python analysis/b11b12_settings.py --rows-report   # every stress row scored
    python analysis/b11b12_settings.py --report2       # protocol2.md's test
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import binomtest
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from grid_centred_heldout import BEYOND as BEYOND_ROWS
from grid_centred_heldout import REFERENCE as REFERENCE_ROWS
from point_margins_heldout import _stats
from stress_table import LEVELS, load_records, row_specs

from damperwatch.atomic import atomic_output
from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import pool_margin
from damperwatch.detectors.point_settings import AXLE_PAIR_SETTINGS, DEFAULT_POINT_SETTINGS

OUT = Path("analysis/output/b11b12")
POINTS = ("B11", "B12")
SETTINGS = {"default": DEFAULT_POINT_SETTINGS, "axle": AXLE_PAIR_SETTINGS}
#: The pool a candidate's margin is set on: calibration records and the two seeds held
#: out before this round (they showed the tail; they are tuning records from now on).
POOL = ("pool", "h2600", "h2810")


def records(which: str, cache: Path) -> list:
    """The records of ``which`` (module docstring)."""
    if which == "pool":
        return [r for s in (800, 801, 810, 811)
                for r in load_records(widened_specs(160, 0, s), cache, 1)]
    if which == "h2600":  # the widened row's records are drawn with seed + 1
        recs = load_records(row_specs("widened", 200, 16, 2599), cache, 1)
        return [r for r in recs if r.metadata["labels"]["failed"] == "none"]
    if which in ("h2810", "h2811", "h2814"):
        return load_records(widened_specs(300, 0, int(which[1:])), cache, 1)
    if which in ("f2812", "f2815"):
        return load_records(widened_specs(0, 8, int(which[1:]), levels=LEVELS), cache, 1)
    if which.startswith("row:"):  # row:NAME@SEED, the stress rows' records of that seed
        name, seed = which[4:].rsplit("@", 1)
        n_healthy, n_per_cell = ROW_COUNTS[int(seed)]
        specs = row_specs(name, n_healthy, n_per_cell, int(seed))
        return load_records([sp for sp in specs if sp.n_records > 0], cache, 1)
    raise SystemExit(f"unknown records {which!r}")


#: Stress rows: healthy records and records per damper and level per row, by seed (2795:
#: the nine reference rows, scored after the first adoption and then, their healthy
#: records, pooled by ``protocol2.md``; 2809: the ten beyond rows, to report; 2813: the
#: reference rows held out by ``protocol2.md``; 2820: held out by protocol 5,
#: ``analysis/output/b2pair_fine/protocol.md``).
ROW_COUNTS = {2795: (60, 2), 2809: (50, 0), 2813: (60, 0), 2820: (60, 0)}


def slug(which: str) -> str:
    """``which`` as a file-name part (``row:mismatch 10 %@2795`` -> ``row-mismatch-10-2795``)."""
    return "-".join("".join(c if c.isalnum() else " " for c in which).split())


def detector(settings: str) -> KalmanDetector:
    return KalmanDetector(points=POINTS, margin=0.0, **SETTINGS[settings]).fit(None)


def score(det: KalmanDetector, rec) -> dict:
    stat, best = _stats(det, [rec])
    lab = rec.metadata["labels"]
    return {"stat": float(stat[0]), "best": str(best[0]), "failed": lab["failed"],
            "level": lab["level"]}


def run(settings: str, which: str, part: str, cache: Path) -> None:
    k, n = (int(x) for x in part.split("/"))
    recs = records(which, cache)
    det = detector(settings)
    path = OUT / f"{settings}_{slug(which)}_part{k}of{n}.json"
    rows = []
    start = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        for i in range(k, len(recs), n):
            rows.append({"id": i, **score(det, recs[i])})
            if len(rows) % 20 == 0:  # a stopped run keeps what it scored
                with atomic_output(path) as tmp:
                    tmp.write_text(json.dumps({"rows": rows, "done": False}))
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps({"rows": rows, "done": True,
                                   "seconds": time.perf_counter() - start}))
    print(f"{path}: {len(rows)} records, {time.perf_counter() - start:.0f} s", flush=True)


STORED = Path("analysis/output/b2pair/b11b12")
STORED_2600 = {"default": "heldout_2600_default_settings.json",
               "axle": "heldout_2600_axle_pair_settings.json"}


def load(settings: str, which: str) -> list[dict]:
    """Stored rows of ``settings`` on ``which``; the pool and seed 2600 as earlier rounds
    stored them (``--check``: the current code gives the same statistics)."""
    if which == "pool":  # the pool files in use hold "axle" since --install
        if settings == "default":
            kept = json.loads((OUT / "default_pool_640.json").read_text())
            stat = [x for v in kept.values() for x in v["statistic"]]
        else:
            stat = [x for s in (800, 801, 810, 811) for x in json.loads(
                (STORED / f"pool_seed{s}.json").read_text())["sets"]["B11,B12"]["statistic"]]
        return [{"id": i, "stat": x} for i, x in enumerate(stat)]
    if which == "h2600":
        stat = json.loads((STORED / STORED_2600[settings]).read_text())["heldout_healthy"]
        return [{"id": i, "stat": x} for i, x in enumerate(stat)]
    rows = []
    for path in sorted(OUT.glob(f"{settings}_{slug(which)}_part*.json")):
        rows += json.loads(path.read_text())["rows"]
    return sorted(rows, key=lambda r: r["id"])


def check(cache: Path) -> None:
    """The current code against the stored statistics of the pool's and seed 2600's first
    two records."""
    for which in ("pool", "h2600"):
        recs = records(which, cache)[:2]
        for settings in SETTINGS:
            det = detector(settings)
            now = [score(det, r)["stat"] for r in recs]
            was = [r["stat"] for r in load(settings, which)[:2]]
            print(which, settings, [f"{a:.6f} / {b:.6f}" for a, b in zip(now, was)])


def _bound(k: int, n: int) -> str:
    return f"{binomtest(k, n).proportion_ci(method='exact').high:.1%}"


def _figures(settings: str, margin: float) -> tuple[str, str]:
    """False alarms on ``h2811`` (with the exact 95 % upper bound) and right damper per
    level on ``f2812`` at ``margin``."""
    held = np.array([r["stat"] for r in load(settings, "h2811")])
    faulty = load(settings, "f2812")
    fa = int((held > margin).sum())
    right = [sum(r["stat"] > margin and r["best"] == r["failed"] for r in faulty
                 if r["level"] == level) for level in LEVELS]
    n = [sum(r["level"] == level for r in faulty) for level in LEVELS]
    return (f"{fa}/{held.size} ({_bound(fa, max(held.size, 1))})",
            " / ".join(map(str, right)) + f" of {max(n)}")


def report() -> str:
    """Markdown: each candidate at its 1140-record margin (the protocol) and, for
    comparison, at the margin of the 640 calibration records alone."""
    lines = ["| settings | pool | margin | false alarms, h2811 (bound) | right damper at "
             "0 / 0.2 / 0.4 / 0.6 / 0.8, f2812 |", "| --- | --- | --- | --- | --- |"]
    for settings in SETTINGS:
        pools = {"1140": [r["stat"] for w in POOL for r in load(settings, w)],
                 "640": [r["stat"] for r in load(settings, "pool")]}
        for name, pool in pools.items():
            margin = pool_margin(np.array(pool))
            fa, right = _figures(settings, margin)
            lines.append(f"| {settings} | {name} | {margin:.4f} | {fa} | {right} |")
    return "\n".join(lines)


def rows_report() -> str:
    """Markdown: the stress rows (``ROW_COUNTS``) under both settings, each at its
    1140-record margin (and the default settings at their old 0.0121 too)."""
    margins = {s: pool_margin(np.array([r["stat"] for w in POOL for r in load(s, w)]))
               for s in SETTINGS}
    cols = [("axle", margins["axle"]), ("default", margins["default"]), ("default", 0.0121)]
    lines = ["| row (seed) | " + " | ".join(f"{s} at {m:.4f}: false alarms; right at 0 / 0.2 / "
                                           "0.4 / 0.6 / 0.8" for s, m in cols) + " |",
             "| --- |" + " --- |" * len(cols)]
    total = {k: [0, 0] for k in range(len(cols))}
    for seed, names in ((2795, REFERENCE_ROWS), (2809, BEYOND_ROWS)):
        for name in names:
            which = f"row:{name}@{seed}"
            cells = []
            for k, (settings, margin) in enumerate(cols):
                rows = load(settings, which)
                if not rows:
                    cells.append("not scored")
                    continue
                h = [r for r in rows if r["failed"] == "none"]
                fa = sum(r["stat"] > margin for r in h)
                total[k][0] += fa
                total[k][1] += len(h)
                f = [r for r in rows if r["failed"] != "none"]
                right = [sum(r["stat"] > margin and r["best"] == r["failed"] for r in f
                             if r["level"] == lv) for lv in LEVELS]
                cells.append(f"{fa}/{len(h)}" + (f"; {' / '.join(map(str, right))} of "
                                                 f"{len(f) // len(LEVELS)}" if f else ""))
            lines.append(f"| {name} ({seed}) | " + " | ".join(cells) + " |")
    lines.append("| all rows, false alarms | " + " | ".join(
        f"{a}/{b}" for a, b in total.values()) + " |")
    return "\n".join(lines)


def pool2(settings: str) -> np.ndarray:
    """``protocol2.md``'s pool: the 1140 of ``POOL`` and the healthy records of seed 2795's
    reference rows (shape (1680,))."""
    ref = [r["stat"] for name in REFERENCE_ROWS for r in load(settings, f"row:{name}@2795")
           if r["failed"] == "none"]
    return np.array([r["stat"] for w in POOL for r in load(settings, w)] + ref)


def report2() -> str:
    """Markdown: ``protocol2.md``'s candidates at their 1680-record margins on R, W and F."""
    lines = ["| settings | margin (1680) | false alarms R, 9 reference rows of 2813 (bound) | "
             "per row | false alarms W, 2814 (bound) | right at 0 / 0.2 / 0.4 / 0.6 / 0.8, "
             "F 2815 |", "| --- | --- | --- | --- | --- | --- |"]
    for settings in SETTINGS:
        margin = pool_margin(pool2(settings))
        per = [[r["stat"] > margin for r in load(settings, f"row:{name}@2813")]
               for name in REFERENCE_ROWS]
        fa_r, n_r = sum(map(sum, per)), sum(map(len, per))
        w = [r["stat"] > margin for r in load(settings, "h2814")]
        f = load(settings, "f2815")
        right = [sum(r["stat"] > margin and r["best"] == r["failed"] for r in f
                     if r["level"] == lv) for lv in LEVELS]
        lines.append(f"| {settings} | {margin:.4f} | {fa_r}/{n_r} ({_bound(fa_r, max(n_r, 1))}) | "
                     f"{' '.join(str(sum(p)) for p in per)} | {sum(w)}/{len(w)} "
                     f"({_bound(sum(w), max(len(w), 1))}) | {' / '.join(map(str, right))} "
                     f"({sum(right)}/{len(f)}) |")
    return "\n".join(lines)


def api_check(cache: Path, which: str = "f2815", every: int = 8) -> None:
    """The installed default (``KalmanDetector(points=POINTS)``, no settings given) against
    the offline verdict of ``axle`` at the installed margin on every ``every``-th record of
    ``which`` (``f2812`` after ``protocol.md``, ``f2815`` after ``protocol2.md``)."""
    det = KalmanDetector(points=POINTS).fit(None)
    recs = records(which, cache)
    rows = {r["id"]: r for r in load("axle", which)}
    differ = 0
    for i in range(0, len(recs), every):
        verdict = det.detect([recs[i]])[0].damper
        r = rows[i]
        offline = r["best"] if r["stat"] > det.margin_ else "none"
        differ += verdict != offline
        print(i, r["failed"], r["level"], verdict, offline, flush=True)
    print(f"margin {det.margin_}; {differ} of {len(range(0, len(recs), every))} verdicts differ")


def install(settings: str = "axle", with_reference: bool = False) -> None:
    """Write B11,B12's pool in use (``point_margins.POOL_DIR``) for ``settings``: its
    entries of the four calibration seeds' files, and one file per added seed (2600, 2810,
    and with ``with_reference`` the healthy records of seed 2795's reference rows, seed
    2795).  The default-settings entries first replaced are kept in
    ``OUT / "default_pool_640.json"``.  ``protocol.md`` installed ``axle``;
    ``protocol2.md`` decides again with the reference rows."""
    from point_margins import POOL_DIR

    kept_path = OUT / "default_pool_640.json"
    kept = json.loads(kept_path.read_text()) if kept_path.exists() else {}
    for seed in (800, 801, 810, 811):
        axle = json.loads((STORED / f"pool_seed{seed}.json").read_text())["sets"]["B11,B12"]
        for path in sorted(POOL_DIR.glob(f"seed{seed}*.json")):
            d = json.loads(path.read_text())
            if "B11,B12" not in d["sets"]:
                continue
            kept.setdefault(path.name, d["sets"]["B11,B12"])
            d["sets"]["B11,B12"] = axle if settings == "axle" else kept[path.name]
            with atomic_output(path) as tmp:
                tmp.write_text(json.dumps(d))
    if not kept_path.exists():
        with atomic_output(kept_path) as tmp:
            tmp.write_text(json.dumps(kept))
    added = [("h2600", 2600), ("h2810", 2810)]
    for which, seed in added:
        stat = [r["stat"] for r in load(settings, which)]
        with atomic_output(POOL_DIR / f"seed{seed}_b11b12.json") as tmp:
            tmp.write_text(json.dumps({"sets": {"B11,B12": {"statistic": stat}}, "seed": seed,
                                       "n_records": len(stat), "detector": SETTINGS[settings]}))
    if with_reference:
        stat = [r["stat"] for name in REFERENCE_ROWS for r in load(settings, f"row:{name}@2795")
                if r["failed"] == "none"]
        with atomic_output(POOL_DIR / "seed2795_b11b12.json") as tmp:
            tmp.write_text(json.dumps({"sets": {"B11,B12": {"statistic": stat}}, "seed": 2795,
                                       "n_records": len(stat), "rows": list(REFERENCE_ROWS),
                                       "detector": SETTINGS[settings]}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", choices=tuple(SETTINGS))
    ap.add_argument("--records", help="pool, h2600, h2810, h2811, f2812 or row:NAME@SEED")
    ap.add_argument("--part", default="0/1")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--install", action="store_true")
    ap.add_argument("--with-reference", action="store_true",
                    help="with --install: seed 2795's reference rows join the pool")
    ap.add_argument("--api-check", action="store_true")
    ap.add_argument("--rows-report", action="store_true")
    ap.add_argument("--report2", action="store_true")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    if args.check:
        check(Path(args.cache))
    elif args.report:
        print(report())
    elif args.install:
        install(args.settings or "axle", args.with_reference)
    elif args.report2:
        print(report2())
    elif args.rows_report:
        print(rows_report())
    elif args.api_check:
        api_check(Path(args.cache))
    else:
        run(args.settings, args.records, args.part, Path(args.cache))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
