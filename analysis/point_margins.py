"""The Kalman bank's decision statistic on healthy records, for every point set.

A healthy bogie's chance lead of "some damper failed" over "healthy" depends on
which points are measured: two points on one wheelset leave the healthy family a
systematic misfit that four points do not.  This script scores healthy records
of the hard conditions (:data:`damperwatch.datasets.conditions.HARD_CONDITIONS`
over every (fs, length) of ``WIDENED_FORMATS``) with the default Kalman bank on
each point set and stores every record's
:meth:`~damperwatch.detectors.kalman.KalmanDetector.decision_statistic`, so the
per-point-set margins (``POINT_SET_MARGINS``) can be chosen and replayed offline.

Seeds: 800 for every set, then 801, 810, 811 for the sets whose pools were widened
(``--seed S -o analysis/output/point_margins_seedS.json``, :data:`EXTRA_SEEDS`;
calibration only, never an evaluation seed: those are 400-700 of ``robust_kalman.py``
and >= 1000 of ``stress_table.py``).  ``--table`` prints ``POINT_SET_MARGINS``:
:func:`~damperwatch.detectors.point_margins.pool_margin` of each set's whole pool.

Usage::

    nice -n 10 python analysis/point_margins.py --n-healthy 160 --seed 800 \
        [--sets pairs,default] [-o analysis/output/point_margins.json]

In parallel, ``--part K/N -o analysis/output/point_margins_partK.json`` per process
(``--table`` and ``point_margins_heldout.py`` read the part files beside ``-o`` too).
The Van Loan round's run: two processes, ``default,pairs`` then
``point_margins_heldout.py`` for those sets, then the other 20 sets; the part files
merged into ``point_margins.json`` afterwards.  The tails round: ``--seed 801`` for
B,B12,B21 and B,B11,B22, ``--seed 810`` for the pairs with B, the diagonal pairs and
those two triples, ``--seed 811`` for B12,B21, B,B12 and the two triples.
Round pairs640 (the table in use, ``POOL_DIR``): ``--seed S --sets P --cache
/tmp/b2pair-cache -o analysis/output/point_margins_2pass/seedS.json`` for S in 801, 810,
811 and each of the nine pairs P other than B21,B22 (default settings; B21,B22 had its
640 from round b2pair), so that every pair's pool holds 640 records of seeds 800, 801,
810 and 811; the entries already in those files were left as they were.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import point_set_key, pool_margin
from damperwatch.simulators.dofs import POINTS


def point_sets(which: str) -> list[tuple[str, ...]]:
    """Point sets named by ``which``: comma-separated ``singles``, ``pairs``, ``triples``,
    ``quads``, ``all5``, ``default`` (the four corner points), or sets like ``B11+B21``."""
    out: list[tuple[str, ...]] = []
    for part in which.split(","):
        if part == "singles":
            out += [(p,) for p in POINTS]
        elif part == "pairs":
            out += list(itertools.combinations(POINTS, 2))
        elif part == "triples":
            out += list(itertools.combinations(POINTS, 3))
        elif part == "quads":
            out += list(itertools.combinations(POINTS, 4))
        elif part == "all5":
            out.append(tuple(POINTS))
        elif part == "default":
            out.append(("B11", "B12", "B21", "B22"))
        else:
            out.append(tuple(part.split("+")))
    return list(dict.fromkeys(out))


#: Seeds of the calibration pools beyond seed 800: ``point_margins_seed<S>.json`` (this
#: script's ``--seed S -o``); seed 801 of the pairs and the corners is also in the
#: ``calibration`` of ``point_margins_heldout/<set>.json`` (first 160: seed 800).
EXTRA_SEEDS = (801, 810, 811)


def calibration_pool(key: str, out_dir: Path = Path("analysis/output"),
                     first: dict | None = None) -> tuple[np.ndarray, list[int]]:
    """Every stored healthy statistic of point set ``key`` (``"B,B12"``) on calibration
    seeds, and the seed of each: 800 (``point_margins.json`` and its part files), then
    each of ``EXTRA_SEEDS`` stored for the set."""
    if first is None:
        first = json.loads((out_dir / "point_margins.json").read_text())["sets"]
        for part in sorted(out_dir.glob("point_margins_part*.json")):
            first.update(json.loads(part.read_text())["sets"])
    stat = list(first[key]["statistic"])
    seeds = [800] * len(stat)
    held = out_dir / "point_margins_heldout" / f"{key}.json"
    for seed in EXTRA_SEEDS:
        path = out_dir / f"point_margins_seed{seed}.json"
        sets = json.loads(path.read_text())["sets"] if path.exists() else {}
        if key in sets:
            more = sets[key]["statistic"]
        elif seed == 801 and held.exists():
            more = json.loads(held.read_text())["calibration"][len(first[key]["statistic"]):]
        else:
            continue
        stat += more
        seeds += [seed] * len(more)
    return np.array(stat), seeds


#: The calibration statistics of the table in use: the relinearised round (two passes of
#: the bank, mismatch 10 %, a track that does not repeat), one file per seed and part.
POOL_DIR = Path(__file__).resolve().parent / "output" / "point_margins_2pass"


def round_pool(key: str, pool_dir: Path = POOL_DIR) -> tuple[np.ndarray, list[int]]:
    """Every healthy statistic of point set ``key`` (``"B,B12"``) stored in ``pool_dir``
    (this script's ``-o`` files), and the seed of each."""
    stat: list[float] = []
    seeds: list[int] = []
    for path in sorted(pool_dir.glob("*.json")):
        d = json.loads(path.read_text())
        more = d["sets"].get(key, {}).get("statistic", [])
        stat += more
        seeds += [d["seed"]] * len(more)
    return np.array(stat), seeds


def table(pool_dir: Path = POOL_DIR, false_alarm_rate: float = 0.01) -> str:
    """``POINT_SET_MARGINS`` as Python source: :func:`pool_margin` of every set stored in
    ``pool_dir``, on its whole pool (:func:`round_pool`)."""
    lines = [f"# analysis/point_margins.py --table: pool_margin at {false_alarm_rate:g}",
             "POINT_SET_MARGINS = {"]
    keys = set()
    for path in pool_dir.glob("*.json"):
        keys |= set(json.loads(path.read_text())["sets"])
    for key in sorted(keys, key=lambda k: (len(k.split(",")), k)):
        stat, seeds = round_pool(key, pool_dir)
        m = pool_margin(stat, false_alarm_rate)
        lines.append(f"    {point_set_key(key.split(','))!r}: {m:.4f},  # {len(stat)} records, "
                     f"seeds {', '.join(str(s) for s in sorted(set(seeds)))}")
    return "\n".join([*lines, "}"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-healthy", type=int, default=160)
    ap.add_argument("--seed", type=int, default=800)
    ap.add_argument("--sets", default="default,pairs")
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("-o", "--output",
                    default="analysis/output/point_margins_2pass/seed800.json",
                    help="statistics file (--table: every file in its folder)")
    ap.add_argument("--part", default="0/1", help="K/N: every N-th set from the K-th")
    ap.add_argument("--mismatch", type=float, default=None,
                    help="the bank's mismatch (default: the detector's, 0.10)")
    ap.add_argument("--second-pass-delay", choices=("search", "profiled"), default=None,
                    help="the bank's second_pass_delay (default: the detector's, 'search'); "
                         "write 'profiled' statistics outside the table's POOL_DIR")
    ap.add_argument("--track-components", default="auto",
                    help="components of the records' track: 'auto' (a track that does not "
                         "repeat within the record: the hard conditions' since the "
                         "relinearised round) or 300 (the paper's, the calibration before)")
    ap.add_argument("--table", action="store_true",
                    help="print POINT_SET_MARGINS from --output (pool_margin) and exit")
    args = ap.parse_args(argv)
    if args.table:
        print(table(Path(args.output).parent))
        return 0
    components = None if args.track_components == "auto" else int(args.track_components)
    changes = {"n_components": components}
    records = load_records(widened_specs(args.n_healthy, 0, args.seed, **changes),
                           Path(args.cache), args.jobs)
    settings = {} if args.mismatch is None else {"mismatch": args.mismatch}
    if args.second_pass_delay is not None:
        settings["second_pass_delay"] = args.second_pass_delay
    out_path = Path(args.output)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out = json.loads(out_path.read_text()) if out_path.exists() else {}
    out.setdefault("sets", {})
    out.update({"seed": args.seed, "n_records": len(records), "detector": settings,
                "track_components": args.track_components,
                "formats": sorted({f"{r.fs:g} Hz, {r.n_samples} samples" for r in records})})
    k, n = (int(x) for x in args.part.split("/"))
    for i, points in enumerate(point_sets(args.sets)):
        if i % n != k:
            continue
        key = ",".join(points)
        start = time.perf_counter()
        # POINT_SET_MARGINS is the bank without the healthy grid (its pools under the
        # grid's rule: grid_centred_pool.py).
        det = KalmanDetector(points=points, margin=0.0, healthy_grid=False,
                             **settings).fit(None)
        prof = det._scan(records)  # lead and its standard error kept apart, to replay rules
        lead, se = det._lead_and_se(prof)
        stat = lead - det.gap_sigmas * se
        out["sets"][key] = {"statistic": stat.tolist(), "lead": lead.tolist(),
                            "se": se.tolist(), "n": prof.n.tolist(),
                            "seconds_per_record": (time.perf_counter() - start) / len(records)}
        q = np.quantile(stat, [0.5, 0.95, 0.99, 1.0])
        print(f"{key:24s} n={stat.size} median {q[0]:+.4f} 95% {q[1]:+.4f} 99% {q[2]:+.4f} "
              f"max {q[3]:+.4f}", flush=True)
        tmp = out_path.with_suffix(".part")
        tmp.write_text(json.dumps(out, indent=1))
        tmp.replace(out_path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
