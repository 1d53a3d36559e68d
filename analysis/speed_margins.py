"""The speed margins of ``damperwatch.detectors.speed_margins.SPEED_MARGINS``, from the
calibration pools, and what they buy at 0.8 of c_b on the tuning records.

The pools: the 640 healthy calibration records of seeds 800, 801, 810 and 811 (the
widened hard conditions), scored by the Kalman bank with ``second_pass_delay=
"profiled"`` and otherwise default settings, for the four corners and all five
points.  Seeds 800 and 801 come from ``analysis/output/point_margins_profiled_delay``
(``point_margins.py --second-pass-delay profiled``, an earlier probe), joined with each
record's speed from the same records scored by ``corner_settings.py`` (checked: the
same formats and lengths; the stored statistics are in record order, as the known
outliers of both show: seed 800 record 37, seed 801 record 80); seeds 810 and 811
from ``corner_settings.py --step profiled --records pool2``.

The tuning records are those of ``corner_settings.py`` (seeds 2770 and 2771, 96
records at 0.8 of c_b, ``--step profiled``): right damper at the flat pool margin and
at the speed margin, by speed band.  Nothing here is an evaluation seed.

Usage::

    python analysis/speed_margins.py            # report
    python analysis/speed_margins.py --table    # the SPEED_MARGINS literal
    python analysis/speed_margins.py --figure docs/figures/evaluation/speed_margin.png
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corner_settings import scored_rows

from damperwatch.detectors.point_margins import pool_margin
from damperwatch.detectors.speed_margins import speed_margin

OUT = Path("analysis/output")
#: The table's pools (``point_margins.py``), where ``--write-pools`` stores these.
POOL_DIR = OUT / "point_margins_2pass"
#: Where the corner sets' earlier entries (second_pass_delay "search") were moved to.
MOVED_DIR = OUT / "point_margins_2pass_search_corners"
SETS = {"B11,B12,B21,B22": "B11+B12+B21+B22", "B,B11,B12,B21,B22": "B+B11+B12+B21+B22"}
BANDS = ((60.0, 74.0), (74.0, 81.0), (81.0, 100.0), (100.0, 130.0), (130.0, 160.0))


def _rows(tag: str, step: str, which: str) -> list[dict]:
    return sorted(scored_rows(tag, step, which), key=lambda r: r["id"])


def pool(points: str) -> tuple[np.ndarray, np.ndarray]:
    """Statistics and speeds [km/h] of the 640 healthy records, shape (640,) each: as
    stored by :func:`write_pools`, else gathered from the scorings."""
    stored = sorted(POOL_DIR.glob("corners_profiled_seed*.json"))
    if stored:
        sets = [json.loads(p.read_text())["sets"][points] for p in stored]
        return (np.concatenate([x["statistic"] for x in sets]),
                np.concatenate([x["speed_kmh"] for x in sets]))
    stat: list[float] = []
    formats: list[str] = []
    for seed in (800, 801):
        d = json.loads((OUT / "point_margins_profiled_delay" / f"seed{seed}.json").read_text())
        stat += d["sets"][points]["statistic"]
        formats += d["formats"]
    # Any scoring of the same 320 records gives their speeds (corner_settings' lp8 run).
    first = _rows("B11+B12+B21+B22", "lp8", "pool")
    if [r["id"] for r in first] != list(range(320)):
        raise SystemExit("corner_settings.py --step lp8 --records pool is incomplete")
    # The stored pools list their records' formats sorted, not in record order.
    if sorted(formats) != sorted(f"{r['fs']:.0f} Hz, {r['n_samples']} samples"
                                 for r in first):
        raise SystemExit("the stored pool and the scored records differ in their formats: "
                         "not the same records")
    speeds = [r["speed_kmh"] for r in first]
    second = _rows(SETS[points], "profiled", "pool2")
    if [r["id"] for r in second] != list(range(320)):
        raise SystemExit(f"corner_settings.py --points {points} --step profiled --records "
                         "pool2 is incomplete")
    stat += [r["stat"] for r in second]
    speeds += [r["speed_kmh"] for r in second]
    return np.array(stat), np.array(speeds)


def report() -> str:
    lines = []
    for points, tag in SETS.items():
        try:
            s, v = pool(points)
        except SystemExit as exc:
            lines.append(f"{points}: {exc}")
            continue
        curve = speed_margin(s, v)
        flat = pool_margin(s)
        lines += [f"### {points}: 640 healthy records, flat pool margin {flat:.4f}, "
                  f"z = {curve.z:.3f}", "",
                  "| knot [km/h] | " + " | ".join(f"{k:.0f}" for k in curve.speeds) + " |",
                  "| --- " * (curve.speeds.size + 1) + "|",
                  "| location | " + " | ".join(f"{x:.4f}" for x in curve.location) + " |",
                  "| spread | " + " | ".join(f"{x:.4f}" for x in curve.spread) + " |",
                  "| margin | " + " | ".join(f"{x:.4f}" for x in curve(curve.speeds)) + " |",
                  ""]
        z = curve.standardise(s, v)
        lines.append(f"largest standardised healthy statistics: "
                     f"{', '.join(f'{x:.2f}' for x in np.sort(z)[-4:][::-1])}")
        rows = _rows(tag, "profiled", "tune") + _rows(tag, "profiled", "slow")
        if not rows:
            lines.append("(no tuning records scored)")
            continue
        fs = np.array([r["stat"] for r in rows])
        fv = np.array([r["speed_kmh"] for r in rows])
        ok = np.array([r["best"] == r["failed"] for r in rows])
        lines += ["", "| speed [km/h] | records at 0.8 | right, flat margin | right, speed "
                  "margin |", "| --- | --- | --- | --- |"]
        for lo, hi in (*BANDS, (60.0, 160.0)):
            m = (fv >= lo) & (fv < hi + (hi == 160.0))
            lines.append(f"| {lo:.0f}-{hi:.0f} | {m.sum()} | {np.sum((fs > flat) & ok & m)} | "
                         f"{np.sum((fs > curve(fv)) & ok & m)} |")
        lines.append("")
    return "\n".join(lines)


#: The ``beyond`` rows of ``stress_table.py`` scored for false alarms (seed 2780, 50
#: healthy records each).
BEYOND = ("beyond: hard", "beyond: mismatch 15 %", "beyond: speed 5 % low",
          "beyond: speed 5 % high", "beyond: speeds 40-200 km/h", "beyond: cross-level 0-2 mm",
          "beyond: sigma 0.5-3.5 mm", "beyond: tolerances 10 %", "beyond: noise 5 %",
          "beyond: paper track synthesis")


#: The reference rows of ``stress_table.py`` scored for false alarms (seed 2793, 40
#: healthy records each).
REFERENCE = ("mismatch 0 %", "mismatch 5 %", "mismatch 10 %", "no cross-level",
             "speed error 3 %", "speed error 5 %", "100 Hz", "500 m", "5 km")


def _upper(k: int, n: int) -> str:
    """Exact (Clopper-Pearson) 95 % upper bound of a rate, in per cent."""
    from scipy.stats import binomtest

    return f"{100 * binomtest(k, n).proportion_ci(0.95).high:.1f} %"


def heldout() -> str:
    """Markdown: held-out seed 2781 (false alarms, right damper at 0.4 and 0.8 by speed),
    the 500 healthy widened records of seed 2713 (held out for these margins: it was
    used only to evaluate the earlier default) and the beyond rows of seed 2780 (false
    alarms), flat margin against speed margin."""
    lines = []
    for points, tag in SETS.items():
        try:
            s, v = pool(points)
        except SystemExit:
            continue
        curve, flat = speed_margin(s, v), pool_margin(s)
        rows = _rows(tag, "profiled", "heldout")
        if not rows:
            continue
        st = np.array([r["stat"] for r in rows])
        sp = np.array([r["speed_kmh"] for r in rows])
        ok = np.array([r["best"] == r["failed"] for r in rows])
        failed = np.array([r["failed"] for r in rows])
        level = np.array([r["level"] for r in rows])
        h = failed == "none"
        fa_flat, fa_curve = int(np.sum(st[h] > flat)), int(np.sum(st[h] > curve(sp[h])))
        more = _rows(tag, "profiled", "row-widened-2713")
        if more:
            ms = np.array([r["stat"] for r in more])
            mv = np.array([r["speed_kmh"] for r in more])
            k_flat, k_curve = int(np.sum(ms > flat)), int(np.sum(ms > curve(mv)))
            lines += [f"### {points}, healthy records of seed 2713 (widened row)", "",
                      f"false alarms: flat margin {k_flat}/{len(more)} (upper bound "
                      f"{_upper(k_flat, len(more))}), speed margin {k_curve}/{len(more)} "
                      f"(upper bound {_upper(k_curve, len(more))}); with seed 2781: flat "
                      f"{k_flat + fa_flat}/{len(more) + h.sum()} (upper bound "
                      f"{_upper(k_flat + fa_flat, len(more) + int(h.sum()))})", ""]
        lines += [f"### {points}, held out (seed 2781)", "",
                  f"false alarms: flat margin {fa_flat}/{h.sum()} (upper bound "
                  f"{_upper(fa_flat, int(h.sum()))}), speed margin {fa_curve}/{h.sum()} "
                  f"(upper bound {_upper(fa_curve, int(h.sum()))})", "",
                  "| level | speed [km/h] | records | right, flat | right, speed margin |",
                  "| --- | --- | --- | --- | --- |"]
        for lv in (0.4, 0.8):
            for lo, hi in (*BANDS, (60.0, 160.0)):
                m = (level == lv) & ~h & (sp >= lo) & (sp < hi + (hi == 160.0))
                lines.append(f"| {lv} | {lo:.0f}-{hi:.0f} | {m.sum()} | "
                             f"{np.sum((st > flat) & ok & m)} | "
                             f"{np.sum((st > curve(sp)) & ok & m)} |")
        lines.append("")
    for points, tag in SETS.items():
        rows = (_rows(tag, "profiled", "levels2790") + _rows(tag, "profiled", "heldout")
                + _rows(tag, "profiled", "level08_2791")
                + _rows(tag, "profiled", "level08_2792"))
        rows = [r for r in rows if r["failed"] != "none"]
        if not rows:
            continue
        s, v = pool(points)
        curve, flat = speed_margin(s, v), pool_margin(s)
        lines += [f"### {points}, every level held out (seeds 2790, 2781, 2791, 2792)", "",
                  "| level | records | right, flat | right, speed margin | severity MAE "
                  "(records) |", "| --- | --- | --- | --- | --- |"]
        for lv in (0.0, 0.2, 0.4, 0.6, 0.8):
            rs = [r for r in rows if r["level"] == lv]
            st = np.array([r["stat"] for r in rs], dtype=float)
            sp = np.array([r["speed_kmh"] for r in rs], dtype=float)
            ok = np.array([r["best"] == r["failed"] for r in rs], dtype=bool)
            sev = [abs(r["remaining_true_damper"] - lv) for r in rs
                   if "remaining_true_damper" in r]
            mae = f"{np.mean(sev):.3f} ({len(sev)})" if sev else "-"
            lines.append(f"| {lv} | {len(rs)} | {np.sum((st > flat) & ok)} | "
                         f"{np.sum((st > curve(sp)) & ok)} | {mae} |")
        lines.append("")
    for (points, tag), (rows_of, seed, what) in itertools.product(
            SETS.items(), ((REFERENCE, 2793, "the reference rows"),
                           (BEYOND, 2780, "beyond the calibration"))):
        s, v = pool(points)
        curve, flat = speed_margin(s, v), pool_margin(s)
        body = []
        for row in rows_of:
            slug = "".join(c if c.isalnum() else "-" for c in row).strip("-")
            rs = _rows(tag, "profiled", f"row-{slug}-{seed}")
            if not rs:
                continue
            st = np.array([r["stat"] for r in rs])
            sp = np.array([r["speed_kmh"] for r in rs])
            body.append(f"| {row} | {len(rs)} | {np.sum(st > flat)} | "
                        f"{np.sum(st > curve(sp))} |")
        if body:
            lines += [f"### {points}, {what} (seed {seed}, healthy records)",
                      "", "| row | records | false alarms, flat | false alarms, speed margin |",
                      "| --- | --- | --- | --- |", *body, ""]
    return "\n".join(lines)


def write_pools() -> None:
    """Store the corner sets' 640-record pools (statistics and speeds) with the table's
    pools (``point_margins_2pass``, one file per seed, ``corners_profiled_seed*.json``),
    and move their entries of the earlier statistic out of that folder (to
    ``point_margins_2pass_search_corners``), so that ``point_margins.py --table`` and the
    tests replay both tables from one folder."""
    per_seed: dict[int, dict] = {}
    for points in SETS:
        s, v = pool(points)
        for k, seed in enumerate((800, 801, 810, 811)):
            part = slice(160 * k, 160 * (k + 1))
            per_seed.setdefault(seed, {})[points] = {"statistic": s[part].tolist(),
                                                     "speed_kmh": v[part].tolist()}
    for seed, sets in per_seed.items():
        (POOL_DIR / f"corners_profiled_seed{seed}.json").write_text(json.dumps(
            {"sets": sets, "seed": seed, "n_records": 160,
             "detector": {"second_pass_delay": "profiled"},
             "source": "analysis/speed_margins.py --write-pools"}))
    MOVED_DIR.mkdir(exist_ok=True)
    for name in ("seed800_part0.json", "seed800_part1.json", "seed801.json"):
        d = json.loads((POOL_DIR / name).read_text())
        moved = {k: d["sets"].pop(k) for k in list(d["sets"]) if k in SETS}
        if moved:
            (MOVED_DIR / name).write_text(json.dumps({**d, "sets": moved}))
            (POOL_DIR / name).write_text(json.dumps(d))


def figure(path: Path) -> None:
    """The four corners' decision statistic against speed: the healthy calibration pool,
    the held-out records at 0.8 of c_b (seeds 2781, 2791, 2792), the flat margin and the
    speed margin (symmetric log scale: the statistic spans -2 to +1 per sample)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points, tag = "B11,B12,B21,B22", SETS["B11,B12,B21,B22"]
    s, v = pool(points)
    curve, flat = speed_margin(s, v), pool_margin(s)
    faulty = [r for which in ("heldout", "level08_2791", "level08_2792")
              for r in _rows(tag, "profiled", which) if r["level"] == 0.8]
    fig, ax = plt.subplots(figsize=(7.5, 5.2))
    ax.scatter(v, s, s=8, c="0.55", label=f"healthy, calibration ({s.size})")
    ax.scatter([r["speed_kmh"] for r in faulty], [r["stat"] for r in faulty], s=10,
               c="tab:red", label=f"one damper at 0.8 of c_b, held out ({len(faulty)})")
    grid = np.linspace(60.0, 160.0, 201)
    ax.axhline(flat, color="k", lw=1.2, label=f"flat margin {flat:.4f} (default)")
    ax.plot(grid, curve(grid), color="tab:blue", lw=1.5,
            label="speed margin (speed_margin=True)")
    ax.set_yscale("symlog", linthresh=0.02)
    ax.set_xlabel("speed given to the detector [km/h]")
    ax.set_ylabel("decision statistic [log-likelihood per sample]")
    ax.set_title("Kalman bank, four corners: a fault at 0.8 of c_b against healthy bogies")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def table() -> str:
    out = []
    for points in SETS:
        s, v = pool(points)
        c = speed_margin(s, v)
        key = tuple(points.split(","))
        out.append(f"    {key!r}: SpeedMargin(  # 640 records, seeds 800, 801, 810, 811\n"
                   f"        speeds=np.array({[float(x) for x in c.speeds]}),\n"
                   f"        location=np.array({[round(float(x), 6) for x in c.location]}),\n"
                   f"        spread=np.array({[round(float(x), 6) for x in c.spread]}),\n"
                   f"        z={c.z:.4f}),")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--heldout", action="store_true",
                    help="the held-out seed 2781 and the beyond rows of seed 2780")
    ap.add_argument("--write-pools", action="store_true",
                    help="store the pools with the table's (once, before --table)")
    ap.add_argument("--figure", metavar="PNG", help="write the statistic-against-speed figure")
    args = ap.parse_args(argv)
    if args.figure:
        figure(Path(args.figure))
        return 0
    if args.write_pools:
        write_pools()
        return 0
    print(table() if args.table else heldout() if args.heldout else report())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
