"""B21,B22 with a candidate bank: its pool, a probe on used seed 2700, a hold-out.

Candidates (``--candidate``): ``elliptic`` (the band limit below) and ``fine`` (the
track profile's cross-level, noise and delay found by bounded scalar searches instead of
the grid, ``track_search="fine"``), each with its outputs in
``analysis/output/b2pair_<candidate>/``.

Issue 8, item 2 asks B21,B22 alone for >= 99 / 95 / 85 % right at 0 / 0.2 / 0.4 of c_b;
the installed bank (order-8 Butterworth at 3 m) has 97 / 94 / 83 % on seed 2700, its
misses at 61-73 km/h where the track's 3 m cut-off lies between the frame's bounce and
pitch.  The records' track is cut sharply at 3 m; the Butterworth misplaces 20 % of the
3-4 m band's power, an elliptic low-pass of the same order (the same states) 2.4 %
(:mod:`damperwatch.detectors.shaping`).  This script scores B21,B22 with
``lowpass="elliptic"`` (everything else the pair's settings), without the margin
(``margin=0``: the statistic stored, decisions replayed at any margin):

* ``--pool S``: the 160 healthy calibration records of seed S (``widened_specs(160, 0,
  S)``: what ``point_margins.py`` scores; 800, 801, 810, 811 make the installed
  pair's pool of 640) into ``pool_seedS.json``;
* ``--probe STAGE``: seed 2700's records of ``pairs640_heldout.py`` (its stages
  ``healthy0``, ``faulty``, ``extra``, ``healthy1``; used: a probe, not evidence) into
  ``probe2700_STAGE.json``;
* ``--heldout S --stage STAGE --lowpass K``: the same design on a fresh seed ``S``
  (``pairs640_heldout.stage_records`` with that seed), for the installed Butterworth and
  the candidate, into ``heldoutS_K_STAGE.json``; ``--rows S``: the nine reference rows of
  seed S (``pairs_reference_rows``), 60 healthy each;
* ``--report``: the tables.

Usage::

    nice -n 10 python analysis/b2pair_elliptic.py --pool 800
    nice -n 10 python analysis/b2pair_elliptic.py --probe faulty
    python analysis/b2pair_elliptic.py --report
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pairs640_heldout as p640
from b11b12_settings import REFERENCE_ROWS
from b11b12_settings import records as named_records
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.point_margins import POINT_SET_MARGINS, pool_margin

OUT = Path("analysis/output/b2pair_elliptic")
#: The candidates' settings (everything else the pair's own).
CANDIDATES: dict[str, dict] = {"elliptic": {"lowpass": "elliptic"},
                               "fine": {"track_search": "fine"}}
POINTS = ("B21", "B22")
KEY = "B21,B22"
CACHE = Path("/tmp/damperwatch-stress-cache")
POOL_SEEDS = (800, 801, 810, 811)


def score(records: list, settings: dict) -> dict:
    """Statistic at zero margin, lead, standard error, best fault, severity and truth."""
    return p640.score(POINTS, records, **settings)


def _write(path: Path, out: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".part")
    tmp.write_text(json.dumps(out, indent=1))
    tmp.replace(path)


def out_dir(candidate: str) -> Path:
    return OUT.parent / f"b2pair_{candidate}"


def run_pool(seed: int, candidate: str = "elliptic") -> None:
    path = out_dir(candidate) / f"pool_seed{seed}.json"
    if path.exists():
        return
    # What point_margins.py scores (the installed pool's records).
    records = load_records(widened_specs(160, 0, seed, n_components=None), CACHE, 1)
    settings = CANDIDATES[candidate]
    _write(path, {"seed": seed, "settings": settings, "records": score(records, settings)})


def run_probe(stage: str, candidate: str = "elliptic") -> None:
    path = out_dir(candidate) / f"probe2700_{stage}.json"
    if path.exists():
        return
    records = p640.stage_records(stage, Path("/tmp/pairs640-cache"))
    settings = CANDIDATES[candidate]
    _write(path, {"seed": p640.SEED, "stage": stage, "settings": settings,
                  "records": score(records, settings)})


def run_heldout(seed: int, stage: str, candidate: str, bank: str, part: str = "0/1") -> None:
    """Protocol 5's hold-out: ``stage`` of the ``pairs640_heldout`` design with ``seed``
    (or ``rows``: the nine reference rows' healthy records of ``seed``), scored by
    ``bank`` (``installed`` or the candidate); ``part`` K/N: every N-th record from the
    K-th."""
    k, n = (int(x) for x in part.split("/"))
    path = out_dir(candidate) / f"heldout{seed}_{bank}_{stage}_part{k}of{n}.json"
    if path.exists():
        return
    if stage == "rows":
        records = [r for name in REFERENCE_ROWS
                   for r in named_records(f"row:{name}@{seed}", CACHE)
                   if r.metadata["labels"]["failed"] == "none"]
    else:
        records = p640.stage_records(stage, CACHE, seed)
    records = records[k::n]
    settings = {} if bank == "installed" else CANDIDATES[candidate]
    _write(path, {"seed": seed, "stage": stage, "bank": bank, "settings": settings,
                  "records": score(records, settings)})


def pool(candidate: str = "elliptic") -> np.ndarray:
    """The candidate's healthy calibration statistics (every pool file found)."""
    stat: list[float] = []
    for seed in POOL_SEEDS:
        path = out_dir(candidate) / f"pool_seed{seed}.json"
        if path.exists():
            stat += json.loads(path.read_text())["records"]["statistic"]
    return np.array(stat)


def _load(paths: list[Path]) -> dict:
    out: dict = {}
    for path in paths:
        if path.exists():
            for k, v in json.loads(path.read_text())["records"].items():
                if isinstance(v, list):
                    out.setdefault(k, []).extend(v)
    return out


def verdicts(r: dict, margin: float) -> dict:
    """False alarms, right damper per level (levels with records only) and severity MAE
    of stored records at ``margin`` (:func:`pairs640_heldout.summary`, reshaped)."""
    summary = p640.summary(r, margin)
    out = {"false_alarms": summary["false_alarms"][0], "healthy": summary["false_alarms"][1],
           "severity_mae": summary["severity_mae"][0]}
    out.update({f"{float(lv):g}": tuple(cell) for lv, cell in summary["right"].items()
                if cell[1]})
    return out


def report(candidate: str = "elliptic") -> str:
    out = out_dir(candidate)
    lines = [f"# B21,B22 with the candidate bank {candidate!r} ({CANDIDATES[candidate]})", ""]
    stat = pool(candidate)
    if stat.size:
        m = pool_margin(stat)
        q = np.quantile(stat, [0.5, 0.99, 1.0])
        lines.append(f"Candidate pool: {stat.size} healthy records, median {q[0]:+.4f}, 99 % "
                     f"{q[1]:+.4f}, largest {q[2]:+.4f}; pool_margin {m:.4f} (installed "
                     f"Butterworth: {POINT_SET_MARGINS[POINTS]:.4f}).")
        lines.append("")
    else:
        m = None
    stages = [s for s in p640.STAGES if (out / f"probe2700_{s}.json").exists()]
    base = _load([p640.OUT / f"{KEY}_{s}.json" for s in stages])
    cand = _load([out / f"probe2700_{s}.json" for s in stages])
    if cand:
        lines += ["## Probe on seed 2700 (used; stages: " + ", ".join(stages) + ")",
                  "", "| bank | margin | false alarms | right at 0 / 0.2 / 0.4 / 0.6 / 0.8 |",
                  "| --- | --- | --- | --- | --- |"]
        for name, r, margin in (("Butterworth (installed)", base, POINT_SET_MARGINS[POINTS]),
                                (candidate, cand, m)):
            if margin is None:
                continue
            v = verdicts(r, margin)
            lv = " / ".join(f"{v[k][0]}/{v[k][1]}" for k in ("0", "0.2", "0.4", "0.6", "0.8")
                            if k in v)
            lines.append(f"| {name} | {margin:.4f} | {v['false_alarms']}/{v['healthy']} | "
                         f"{lv} |")
        lines.append("")
    return "\n".join(lines)


def _heldout(candidate: str, seed: int, bank: str, stages: tuple[str, ...]) -> dict:
    return _load([path for stage in stages for path in
                  sorted(out_dir(candidate).glob(f"heldout{seed}_{bank}_{stage}_part*.json"))])


def heldout_report(candidate: str = "fine", seed: int = 2819, rows_seed: int = 2820) -> str:
    """Protocol 5's table and its four conditions, from whatever has been scored."""
    stat = pool(candidate)
    margins = {"installed": POINT_SET_MARGINS[POINTS], candidate: pool_margin(stat)}
    lines = [f"# Protocol 5: B21,B22, installed bank against {candidate!r}, held out on "
             f"seeds {seed} and {rows_seed}", "",
             f"Margins: installed {margins['installed']:.4f}; {candidate} "
             f"{margins[candidate]:.4f} (`pool_margin` of {stat.size} healthy calibration "
             "records).", "",
             f"| bank | false alarms, {seed} widened | false alarms, {rows_seed} reference "
             "rows | right at 0 / 0.2 / 0.4 / 0.6 / 0.8 | right at 0-0.4 | severity MAE |",
             "| --- | --- | --- | --- | --- | --- |"]
    got = {}
    for bank in ("installed", candidate):
        r = _heldout(candidate, seed, bank, ("faulty", "extra", "healthy0", "healthy1"))
        rows = _heldout(candidate, rows_seed, bank, ("rows",))
        if not r:
            continue
        v = verdicts(r, margins[bank])
        fa_rows = (int((np.array(rows["statistic"]) > margins[bank]).sum()),
                   len(rows["statistic"])) if rows else (0, 0)
        mae = v["severity_mae"]
        levels = [k for k in ("0", "0.2", "0.4", "0.6", "0.8") if k in v]
        low = sum(v[k][0] for k in ("0", "0.2", "0.4") if k in v)
        low_n = sum(v[k][1] for k in ("0", "0.2", "0.4") if k in v)
        got[bank] = {"v": v, "rows": fa_rows, "low": low}
        lines.append(f"| {bank} | {v['false_alarms']}/{v['healthy']} | {fa_rows[0]}/{fa_rows[1]} | "
                     + " / ".join(f"{v[k][0]}/{v[k][1]}" for k in levels)
                     + f" | {low}/{low_n} | {mae:.3f} |")
    if len(got) == 2:
        c, i = got[candidate], got["installed"]
        checks = [("1. false alarms on the widened healthy records <= 2",
                   c["v"]["false_alarms"] <= 2),
                  ("2. false alarms on the reference rows <= 5", c["rows"][0] <= 5),
                  ("3. right at 0-0.4 at least 3 more than installed", c["low"] >= i["low"] + 3),
                  ("4. no level more than 1 fewer right than installed",
                   all(c["v"][k][0] >= i["v"][k][0] - 1 for k in i["v"]
                       if k not in ("false_alarms", "healthy", "severity_mae")))]
        lines += ["", "Conditions (protocol.md):", ""]
        lines += [f"- {name}: {'met' if ok else 'NOT met'}" for name, ok in checks]
        lines.append("")
        lines.append("Adopted." if all(ok for _, ok in checks) else "Not adopted.")
    return "\n".join(lines)


#: The installed pool's files (``point_margins.POOL_DIR``) holding B21,B22, by seed.
POOL_FILES = {800: "seed800_part1.json", 801: "seed801.json", 810: "seed810.json",
              811: "seed811.json"}
#: Where the grid search's statistics go in those files once a candidate is installed.
GRID_KEY = "B21,B22 (track_search grid, before protocol 5)"


def install(candidate: str = "fine") -> None:
    """Protocol 5 adopted: the candidate's pool statistics become B21,B22's entries of
    the table's pool files (the same records; the grid search's kept under
    ``GRID_KEY``), so that ``point_margins.py --table`` and the tests replay its margin."""
    pool_dir = Path(__file__).resolve().parent / "output" / "point_margins_2pass"
    for seed, name in POOL_FILES.items():
        path = pool_dir / name
        d = json.loads(path.read_text())
        fine = json.loads((out_dir(candidate) / f"pool_seed{seed}.json").read_text())["records"]
        if d["sets"][KEY]["n"] != fine["n"]:
            raise SystemExit(f"{path}: not the same records as the candidate's pool")
        d["sets"].setdefault(GRID_KEY, d["sets"][KEY])
        d["sets"][KEY] = {k: fine[k] for k in ("statistic", "lead", "se", "n")}
        _write(path, d)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pool", type=int)
    ap.add_argument("--probe")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--candidate", choices=sorted(CANDIDATES), default="elliptic")
    ap.add_argument("--heldout", type=int, help="a fresh seed of protocol 5")
    ap.add_argument("--stages", default="faulty,extra,healthy0,healthy1,rows")
    ap.add_argument("--bank", default="installed,candidate")
    ap.add_argument("--part", default="0/1", help="K/N: every N-th record from the K-th")
    ap.add_argument("--heldout-report", action="store_true", help="protocol 5's table")
    ap.add_argument("--install", action="store_true",
                    help="protocol 5 adopted: the candidate's pool into the table's files")
    ap.add_argument("--generate", action="store_true",
                    help="with --heldout: only generate (cache) the stages' records")
    args = ap.parse_args(argv)
    if args.heldout is not None:
        for stage in args.stages.split(","):
            if args.generate:
                n = (sum(1 for name in REFERENCE_ROWS
                         for _ in named_records(f"row:{name}@{args.heldout}", CACHE))
                     if stage == "rows" else
                     len(p640.stage_records(stage, CACHE, args.heldout)))
                print(args.heldout, stage, n, "records", flush=True)
                continue
            for bank in args.bank.split(","):
                run_heldout(args.heldout, stage, args.candidate,
                            bank if bank == "installed" else args.candidate, args.part)
    if args.pool is not None:
        run_pool(args.pool, args.candidate)
    if args.probe:
        for stage in args.probe.split(","):
            run_probe(stage, args.candidate)
    if args.report:
        print(report(args.candidate))
    if args.heldout_report:
        print(heldout_report(args.candidate))
    if args.install:
        install(args.candidate)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
