"""The ten pairs at their margins from pools of 640, held out on seed 2700 (issue 8, item 2).

Held-out records (seed 2700, never used before to set or choose anything): the
``widened`` row of ``stress_table.py`` (``row_specs("widened", 200, 4, 2699)``, drawn with
seed 2700, parts 0-7: 200 healthy records and 4 per damper and level, a quarter in each
(fs, length) of ``WIDENED_FORMATS``, 16 per level), the same records for every pair.  For
B21,B22 alone, more faulty records of the same seed at the levels the issue sets targets
for (``sub_seed`` parts 8-15 of seed 2700; the row takes 0-7): 3 per damper, format and level
at 0, 0.2 and 0.4, and 3 more at 0 (``extra_specs``), so that with the row's 16 it has
112 records at 0 and 64 at 0.2 and at 0.4.

Every record's decision statistic at zero margin (lead, standard error, samples), its
best fault and the severity given the true damper are stored per pair and stage in
``analysis/output/pairs640_heldout2700/<pair>_<stage>.json``, so the false alarms and the
right damper at any margin replay offline: ``--report`` at ``POINT_SET_MARGINS`` as it is
now and the false alarms at the margins of git revision ``--compare`` (default 79a25be:
eight pairs on 160-record pools).  Stages, scored in this order so that a run cut short
still has every pair: ``healthy0`` (the first 25 healthy records of each format),
``faulty``, ``extra`` (B21,B22 only), ``healthy1`` (the other 25 of each format).

Usage::

    nice -n 10 python analysis/pairs640_heldout.py --generate --cache /tmp/pairs640-cache
    nice -n 10 python analysis/pairs640_heldout.py --cache /tmp/pairs640-cache
    python analysis/pairs640_heldout.py --report [--compare 79a25be]
    python analysis/pairs640_heldout.py --gap-replay
    python analysis/pairs640_heldout.py --figure docs/figures/evaluation/pairs_heldout2700.png
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from point_margins import point_sets
from point_margins_heldout import tabled_margins
from stress_table import load_records, row_specs

from damperwatch.datasets.conditions import WIDENED_FORMATS, condition_specs, sub_seed
from damperwatch.detectors.evaluation import truth_table
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import POINT_SET_MARGINS

OUT = Path("analysis/output/pairs640_heldout2700")
SEED = 2700
LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
#: Order of the pairs: the four that had false alarms on seed 2100 first.
ORDER = "B+B11,B+B12,B+B22,B11+B22,B+B21,B11+B12,B11+B21,B12+B21,B12+B22,B21+B22"


def extra_specs(seed: int = SEED) -> list:
    """The extra faulty specs of B21,B22: per format, 3 per damper at 0, 0.2 and 0.4
    (``sub_seed`` parts 9, 11, 13, 15 of ``seed``) and 3 per damper at 0 (parts 8, 10, 12,
    14); the widened row takes parts 0-7."""
    out = []
    for i, (fs, length) in enumerate(WIDENED_FORMATS):
        part = 4 + i  # sub-seeds 8-15: the widened row takes 0-7
        spec = condition_specs(0, 3, seed, part=part, fs=fs, length=length,
                               levels=(0.0, 0.2, 0.4))[0]
        out.append(spec)
        out.append(dataclasses.replace(spec, levels=(0.0,), seed=sub_seed(seed, 2 * part)))
    return out


def score(points: tuple[str, ...], records: list, **settings) -> dict:
    """Decision statistic, best fault and severity given the truth of every record
    (``settings``: of the ``KalmanDetector``, its defaults else)."""
    return score_detector(KalmanDetector(points=points, margin=0.0, **settings).fit(None),
                          records)


def score_detector(det: KalmanDetector, records: list) -> dict:
    """:func:`score` with a fitted bank (its margin plays no part)."""
    t0 = time.process_time()
    prof = det._scan(records)
    lead, se = det._lead_and_se(prof)
    stat = lead - det.gap_sigmas * se
    cls = det._class_ll(prof.ll)
    best = np.array(["11", "12", "21", "22"])[np.argmax(cls[:, 1:], axis=1)]
    truth = truth_table(records)
    failed = [str(f) for f in truth["failed"]]
    sev = det._severity(prof, failed)
    return {"statistic": stat.tolist(), "lead": lead.tolist(), "se": se.tolist(),
            "n": prof.n.tolist(), "best": best.tolist(), "failed": failed,
            "remaining": truth["remaining"].tolist(), "severity": sev.tolist(),
            "speed_kmh": truth["speed_kmh"].tolist(),
            "cpu_seconds_per_record": (time.process_time() - t0) / len(records)}


def _write(path: Path, out: dict) -> None:
    tmp = path.with_suffix(".part")
    tmp.write_text(json.dumps(out, indent=1))
    tmp.replace(path)


def stage_records(stage: str, cache: Path, seed: int = SEED) -> list:
    """The held-out records of one stage: ``healthy0`` (the first 25 healthy records of
    each format, 100), ``faulty`` (the row's 80), ``healthy1`` (the other 100), ``extra``
    (B21,B22's, :func:`extra_specs`); ``seed`` 2700 but for the same design elsewhere."""
    if stage == "extra":
        return load_records(extra_specs(seed), cache, 1)
    specs = row_specs("widened", 200, 4, seed - 1)  # healthy, faulty of each format
    if stage == "faulty":
        return load_records(specs[1::2], cache, 1)
    half = slice(0, 25) if stage == "healthy0" else slice(25, 50)
    return [r for s in specs[0::2] for r in load_records([s], cache, 1)[half]]


#: Stages in the order they are scored: 100 healthy and the faulty records of every pair,
#: B21,B22's extra records, then the other 100 healthy records of every pair.
STAGES = ("healthy0", "faulty", "extra", "healthy1")


def run(args) -> None:
    cache = Path(args.cache)
    OUT.mkdir(parents=True, exist_ok=True)
    for stage in args.stages.split(","):
        records = stage_records(stage, cache)
        sets = ["B21+B22"] if stage == "extra" else args.sets.split(",")
        for points in point_sets(",".join(sets)):
            key = ",".join(points)
            path = OUT / f"{key}_{stage}.json"
            if path.exists():
                continue
            t0 = time.perf_counter()
            _write(path, {"points": key, "seed": SEED, "stage": stage,
                          "records": score(points, records)})
            print(f"{key} {stage} ({len(records)} records): {time.perf_counter() - t0:.0f} s",
                  flush=True)


def stored(key: str, stages: tuple[str, ...] = STAGES) -> tuple[dict, list[str]]:
    """The pair's stored held-out records of ``stages``, merged, and the stages found."""
    out: dict = {}
    found = []
    for stage in stages:
        path = OUT / f"{key}_{stage}.json"
        if not path.exists():
            continue
        found.append(stage)
        r = json.loads(path.read_text())["records"]
        for k, v in r.items():
            if isinstance(v, list):
                out.setdefault(k, []).extend(v)
    return out, found


def upper_bound(k: int, n: int) -> float:
    """Upper end of the exact (Clopper-Pearson) two-sided 95 % interval of k in n."""
    return float(binomtest(k, n).proportion_ci(0.95).high)


def summary(r: dict, margin: float) -> dict:
    """False alarms, right damper per level and severity MAE at ``margin``."""
    stat = np.array(r["statistic"])
    failed = np.array(r["failed"])
    best = np.array(r["best"])
    level = np.round(np.array(r["remaining"]), 1)
    healthy = failed == "none"
    k, n = int((stat[healthy] > margin).sum()), int(healthy.sum())
    right = (stat > margin) & (best == failed)
    cells = {f"{lv:.1f}": [int(right[~healthy & (level == lv)].sum()),
                           int((~healthy & (level == lv)).sum())] for lv in LEVELS}
    sev = np.abs(np.array(r["severity"]) - np.array(r["remaining"]))[~healthy]
    return {"false_alarms": [k, n], "upper_bound": upper_bound(k, n) if n else None,
            "right": cells,
            "severity_mae": [float(sev.mean()) if sev.size else None, int(sev.size)],
            "largest_healthy": float(stat[healthy].max()) if n else None}


def report(compare: str = "79a25be") -> str:
    """Markdown table of every stored pair at ``POINT_SET_MARGINS`` as it is now, with the
    margin and false alarms at git revision ``compare``: the row's records (every stage
    but ``extra``), then B21,B22 with its extra records."""
    old = tabled_margins(compare)
    head = (f"| points | margin at {compare} -> now | false alarms now (95 % upper) | "
            f"false alarms at {compare}'s margin | largest held-out healthy | right damper "
            "% at 0 / 0.2 / 0.4 / 0.6 / 0.8 of c_b (records per level) | severity MAE "
            "(faulty records) |")
    rows = [head, "|" + " --- |" * (head.count("|") - 1)]
    keys = [k.replace("+", ",") for k in ORDER.split(",")]
    row_stages = tuple(s for s in STAGES if s != "extra")
    for key, stages in [(k, row_stages) for k in keys] + [("B21,B22", STAGES)]:
        r, found = stored(key, stages)
        if not r or (stages == STAGES and "extra" not in found):
            continue
        m = POINT_SET_MARGINS[tuple(key.split(","))]
        s, so = summary(r, m), summary(r, old[key])
        k, n = s["false_alarms"]
        counts = [b for _, b in s["right"].values()]
        cells = " / ".join("-" if b == 0 else f"{round(100 * a / b)}"
                           for a, b in s["right"].values())
        cells += (f" ({counts[0]})" if len(set(counts)) == 1
                  else f" ({' / '.join(str(b) for b in counts)})")
        name = key if stages == row_stages else f"{key}, with its extra records"
        mae, n_f = s["severity_mae"]
        rows.append(f"| {name} | {old[key]:.4f} -> {m:.4f} | {k}/{n} "
                    f"({100 * s['upper_bound']:.1f} %) | {so['false_alarms'][0]}/"
                    f"{so['false_alarms'][1]} | {s['largest_healthy']:.4f} | {cells} | "
                    f"{'-' if mae is None else f'{mae:.3f}'} ({n_f}) |")
    return "\n".join(rows)


def figure(path: Path) -> None:
    """Right damper per level (with exact 95 % intervals) and false alarms of every pair
    at ``POINT_SET_MARGINS``, B21,B22 with its extra records: one PNG."""
    from damperwatch.figures import pyplot, save_png

    plt = pyplot()
    keys = [k.replace("+", ",") for k in ORDER.split(",")]
    fig, (ax, ax_fa) = plt.subplots(1, 2, figsize=(12.0, 4.6),
                                    gridspec_kw={"width_ratios": [3, 1.4]})
    x = np.arange(len(LEVELS))
    width = 0.8 / len(keys)
    fa = []
    for i, key in enumerate(keys):
        stages = STAGES if key == "B21,B22" else tuple(s for s in STAGES if s != "extra")
        r, _ = stored(key, stages)
        s = summary(r, POINT_SET_MARGINS[tuple(key.split(","))])
        k = np.array([a for a, _ in s["right"].values()])
        n = np.array([b for _, b in s["right"].values()])
        ci = [binomtest(int(a), int(b)).proportion_ci(0.95) for a, b in zip(k, n)]
        lo, hi = np.array([c.low for c in ci]), np.array([c.high for c in ci])
        rate = k / n
        ax.errorbar(x + (i - len(keys) / 2 + 0.5) * width, 100 * rate,
                    yerr=100 * np.vstack([rate - lo, hi - rate]), fmt="o", ms=4, capsize=2,
                    label=key + (" (+ extra records)" if key == "B21,B22" else ""))
        fa.append((key, *s["false_alarms"], s["upper_bound"]))
    ax.set_xticks(x, [f"{lv:g}" for lv in LEVELS])
    ax.set_xlabel("remaining damping of the failed damper [fraction of c_b]")
    ax.set_ylabel("right damper [%] (exact 95 % interval)")
    ax.set_ylim(-5, 105)
    ax.axhline(80, color="0.7", lw=0.8, ls=":")
    ax.legend(fontsize=7, ncol=2, loc="lower left")
    ax.set_title(f"Ten pairs, held out on seed {SEED} (16 faulty records per level; "
                 "B21,B22 112/64/64 at 0/0.2/0.4)", fontsize=9)
    y = np.arange(len(fa))
    rates = np.array([100 * k / n for _, k, n, _ in fa])
    upper = np.array([100 * u for *_, u in fa])
    ax_fa.barh(y, rates, color="C3", label="false alarms")
    ax_fa.errorbar(rates, y, xerr=[np.zeros_like(rates), upper - rates], fmt="none",
                   ecolor="k", capsize=3, label="exact 95 % upper bound")
    ax_fa.axvline(1.0, color="0.5", ls="--", lw=0.8, label="target 1 %")
    ax_fa.set_yticks(y, [f"{key} ({k}/{n})" for key, k, n, _ in fa], fontsize=8)
    ax_fa.invert_yaxis()
    ax_fa.set_xlabel("false alarms on healthy records [%]")
    ax_fa.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    save_png(fig, path)


def gap_replay(key: str = "B21,B22", gaps=(0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)) -> str:
    """Markdown: a probe of the stored statistics (seed 2700 is used; nothing set from it).

    The statistic is the best fault's lead per sample less ``gap_sigmas`` standard errors
    of it; with each ``gaps`` value the margin is the second largest of the 200 held-out
    healthy statistics (a 1 % point's stand-in) and the right damper is counted at 0, 0.2
    and 0.4 of c_b.
    """
    r, _ = stored(key)
    lead, se = np.array(r["lead"]), np.array(r["se"])
    healthy = np.array(r["failed"]) == "none"
    right = np.array(r["best"]) == np.array(r["failed"])
    level = np.array(r["remaining"])
    lines = [f"| gap_sigmas | margin (2nd of {healthy.sum()} healthy) | right at 0 / 0.2 / 0.4 "
             "(records) |", "| --- | --- | --- |"]
    for g in gaps:
        stat = lead - g * se
        m = np.sort(stat[healthy])[-2]
        got = [int((right & (stat > m) & (level == lv) & ~healthy).sum()) for lv in LEVELS[:3]]
        n = [int(((level == lv) & ~healthy).sum()) for lv in LEVELS[:3]]
        lines.append(f"| {g:g} | {m:.4f} | {' / '.join(map(str, got))} "
                     f"(of {' / '.join(map(str, n))}) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default=ORDER)
    ap.add_argument("--stages", default=",".join(STAGES))
    ap.add_argument("--cache", default="/tmp/pairs640-cache")
    ap.add_argument("--generate", action="store_true",
                    help="only simulate the records into --cache (no scoring)")
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--gap-replay", action="store_true",
                    help="B21,B22: right damper at 0-0.4 with gap_sigmas 0-3 (a probe)")
    ap.add_argument("--figure", metavar="PNG",
                    help="write the right damper per level and the false alarms of every "
                         "pair to this PNG (from the stored statistics)")
    ap.add_argument("--compare", default="79a25be",
                    help="with --report: the git revision of the margins before")
    args = ap.parse_args(argv)
    if args.figure:
        figure(Path(args.figure))
        return 0
    if args.report:
        print(report(args.compare))
        return 0
    if args.gap_replay:
        print(gap_replay())
        return 0
    if args.generate:
        specs = row_specs("widened", 200, 4, SEED - 1) + extra_specs()
        print(len(load_records(specs, Path(args.cache), 1)), "records")
        return 0
    run(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
