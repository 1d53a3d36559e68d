"""The pre-declared held-out test of the healthy grid for the four corners (seeds 2800-2803).

Protocol: ``analysis/output/grid_centred_protocol.md``, committed (f387461) before any
record of these seeds was generated.  Every record is scored by the default bank
(``corner_settings.py``, step ``profiled``); those near the margin by the grid too
(``grid_centred_pool.py``).  The candidate's verdict is the grid's where the default
statistic lies in ``GRID_GATE`` (label-blind, as
:class:`~damperwatch.detectors.kalman.KalmanDetector` with ``healthy_grid`` decides), the
default's elsewhere; its margin is ``GRID27_MARGINS`` (the 27-centre grid's), the default's
``POINT_SET_MARGINS``.

Usage::

    python analysis/grid_centred_heldout.py [--points B,B11,B12,B21,B22]

writes ``analysis/output/grid_centred_heldout.md`` (all five: ``..._B+B11+B12+B21+B22.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corner_settings import scored_rows
from grid_centred_pool import GRID27_MARGINS, grid_path
from grid_centred_pool import TAG as CORNERS
from scipy.stats import binomtest

from damperwatch.detectors.healthy_grid import in_grid_gate
from damperwatch.detectors.point_margins import POINT_SET_MARGINS

BEYOND = ("beyond: mismatch 15 %", "beyond: tolerances 10 %", "beyond: speed 5 % low",
          "beyond: speed 5 % high", "beyond: speeds 40-200 km/h",
          "beyond: cross-level 0-2 mm", "beyond: sigma 0.5-3.5 mm", "beyond: noise 5 %",
          "beyond: paper track synthesis", "beyond: hard")
#: (label, stored name) of the protocol's sets, in its order.
SETS = ([("(a) widened, 300 healthy", "healthy300_2800"),
         ("(b) widened, 96 at 0.8 of c_b", "level08_2801"),
         ("(c) mismatch 10 %, 60 healthy", "row-mismatch-10-2802")]
        + [(f"(d) {r[8:]}, 50 healthy",
            "row-" + "".join(c if c.isalnum() else "-" for c in r).strip("-") + "-2803")
           for r in BEYOND])


#: Held out for the grid too, but not part of the protocol: seed 2797 at 0.8 of c_b, scored
#: without the grid the stop before (never used to set or choose it).
EXTRA = [("(extra) widened, 96 at 0.8 of c_b, seed 2797", "level08_2797"),
         ("(addendum 2) widened, 96 at 0.8 of c_b, seed 2804", "level08_2804"),
         ("(addendum 2) widened, 300 healthy, seed 2805", "healthy300_2805")]


def verdicts(name: str, tag: str) -> list[dict]:
    """Each record's default and candidate statistic and best fault (points ``tag``)."""
    default = scored_rows(tag, "profiled", name)
    if not default:
        raise FileNotFoundError(name)
    path = grid_path(name, tag)
    grid = {r["id"]: r for r in json.loads(path.read_text())["records"]}  # may be missing
    out = []
    for r in default:
        g = r
        if in_grid_gate(r["stat"]):
            if r["id"] not in grid:
                raise SystemExit(f"{name}: record {r['id']} is in the gate but not grid-scored")
            g = grid[r["id"]]
        out.append({"failed": r["failed"], "level": r.get("level"),
                    "default": (r["stat"], r["best"]),
                    "grid": (g["stat"], g["best"]), "rescored": g is not r})
    return out


def counts(rows: list[dict], m_default: float, m_grid: float) -> dict:
    h = [r for r in rows if r["failed"] == "none"]
    f = [r for r in rows if r["failed"] != "none"]
    out = {"n_healthy": len(h), "n_faulty": len(f), "rescored": sum(r["rescored"] for r in rows)}
    for tag, m in (("default", m_default), ("grid", m_grid)):
        out[f"fa_{tag}"] = sum(r[tag][0] > m for r in h)
        out[f"right_{tag}"] = sum(r[tag][0] > m and r[tag][1] == r["failed"] for r in f)
    return out


#: The nine reference rows of seed 2795 (60 healthy and 2 per damper and level each),
#: scored without the grid the stop before; the mismatch-10 % row's healthy records were
#: probed for the grid (seen), the rest never used to set or choose it.
REFERENCE = ("mismatch 0 %", "mismatch 5 %", "mismatch 10 %", "no cross-level",
             "speed error 3 %", "speed error 5 %", "100 Hz", "500 m", "5 km")


def reference_table(tag: str, m_default: float, m_grid: float) -> list[str]:
    """Markdown rows: per reference row, right damper per level and false alarms, default
    against grid."""
    lines = ["| row (seed 2795) | grid-scored | right at 0 / 0.2 / 0.4 / 0.6 / 0.8, default | "
             "grid | false alarms, default | grid |", "| --- | --- | --- | --- | --- | --- |"]
    for row in REFERENCE:
        name = "row-" + "".join(c if c.isalnum() else "-" for c in row).strip("-") + "-2795"
        try:
            v = verdicts(name, tag)
        except FileNotFoundError:
            lines.append(f"| {row} | not scored | | | | |")
            continue
        cells = []
        for key, m in (("default", m_default), ("grid", m_grid)):
            right = []
            for lv in (0.0, 0.2, 0.4, 0.6, 0.8):
                f = [r for r in v if r["failed"] != "none" and abs(r["level"] - lv) < 1e-9]
                right.append(f"{sum(r[key][0] > m and r[key][1] == r['failed'] for r in f)}")
            h = [r for r in v if r["failed"] == "none"]
            cells.append((" / ".join(right) + f" of {len(f)}",
                          f"{sum(r[key][0] > m for r in h)}/{len(h)}"))
        lines.append(f"| {row} | {sum(r['rescored'] for r in v)} | {cells[0][0]} | "
                     f"{cells[1][0]} | {cells[0][1]} | {cells[1][1]} |")
    return lines


def pooled(res: dict, kind: str, names: tuple[str, ...]) -> list[str]:
    """One line: the grid's and the default's pooled count over ``names`` (right damper at
    0.8 of c_b, or false alarms), with the grid's exact (Clopper-Pearson) 95 % interval;
    nothing if a set is not scored."""
    if any(n not in res for n in names):
        return []
    n = sum(res[x]["n_faulty" if kind == "right" else "n_healthy"] for x in names)
    k = sum(res[x][f"{kind}_grid"] for x in names)
    k0 = sum(res[x][f"{kind}_default"] for x in names)
    lo, hi = binomtest(k, n).proportion_ci(method="exact")
    seeds = " + ".join(x.rsplit("_", 1)[1] for x in names)
    what = "right damper at 0.8 of c_b" if kind == "right" else "false alarms"
    return [f"{what}, seeds {seeds}: grid {k}/{n} = {k / n:.1%} (exact 95 % interval "
            f"{lo:.1%}-{hi:.1%}); default {k0}/{n}", ""]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default=CORNERS.replace("+", ","))
    points = tuple(sorted(ap.parse_args(argv).points.split(",")))
    tag = "+".join(points)
    m_default, m_grid = POINT_SET_MARGINS[points], GRID27_MARGINS[points]
    lines = [f"# Healthy grid, {','.join(points)}: held-out test (margins {m_default} "
             f"default, {m_grid} grid)", "",
             "| set | records | grid-scored | default | grid |", "| --- | --- | --- | --- | --- |"]
    res = {}
    for label, name in SETS + EXTRA:
        try:
            c = counts(verdicts(name, tag), m_default, m_grid)
        except FileNotFoundError:
            lines.append(f"| {label} | not scored | | | |")
            continue
        res[name] = c
        if c["n_faulty"]:
            cells = (f"right {c['right_default']}/{c['n_faulty']}",
                     f"right {c['right_grid']}/{c['n_faulty']}")
        else:
            cells = (f"FA {c['fa_default']}/{c['n_healthy']}",
                     f"FA {c['fa_grid']}/{c['n_healthy']}")
        lines.append(f"| {label} | {c['n_healthy'] + c['n_faulty']} | {c['rescored']} | "
                     f"{cells[0]} | {cells[1]} |")
    rows = [n for _, n in SETS[2:] if n in res]
    a, b, b2 = (res.get(n) for n in ("healthy300_2800", "level08_2801", "level08_2797"))
    if b and b2:
        lines += ["", *pooled(res, "right", ("level08_2801", "level08_2797")),
                  *pooled(res, "right", ("level08_2801", "level08_2797", "level08_2804")),
                  *pooled(res, "fa", ("healthy300_2800", "healthy300_2805"))]
    fa_d = sum(res[n]["fa_default"] for n in rows)
    fa_g = sum(res[n]["fa_grid"] for n in rows)
    n_h = sum(res[n]["n_healthy"] for n in rows)
    if lines[-1]:
        lines.append("")
    lines += [f"(c) + (d): false alarms {fa_d}/{n_h} default, {fa_g}/{n_h} grid "
              f"({len(rows)} of {len(SETS) - 2} rows scored)", ""]
    checks = [("1. (a) grid FA <= 3/300 and <= default's",
               a is not None and a["fa_grid"] <= 3 and a["fa_grid"] <= a["fa_default"]),
              ("2. (b) grid right >= default's",
               b is not None and b["right_grid"] >= b["right_default"]),
              ("3. (c)+(d) grid FA <= default's",
               len(rows) == len(SETS) - 2 and fa_g <= fa_d)]
    lines += [f"- {text}: {'met' if ok else 'NOT met'}" for text, ok in checks]
    lines.append(f"\nAdopted: {'yes' if all(ok for _, ok in checks) else 'no'}")
    lines += ["", "Reference rows, held out for the grid (outside the protocol):", "",
              *reference_table(tag, m_default, m_grid)]
    text = "\n".join(lines) + "\n"
    suffix = "" if tag == CORNERS else f"_{tag}"
    Path(f"analysis/output/grid_centred_heldout{suffix}.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
