"""What the corner sets' decision rule trades: 20 % damper losses found against false alarms
beyond the calibration family.

The Kalman bank's statistic is the best fault's lead over the healthy bogie less ``k``
standard errors of that lead (``gap_sigmas``); its flat margin is ``pool_margin`` of the
statistic on the 640 healthy calibration records (seeds 800, 801, 810, 811), and its
speed margin ``speed_margin`` on the same records.  Every scored record stores its lead
and standard error (``corner_settings.py``), so any ``k`` and either margin is applied
offline.  For each rule this prints, and draws:

* right damper at 0.8 of c_b: tuning seeds 2770 and 2771 (96 records), the earlier
  held-out seeds 2781, 2791 and 2792 (240), the fresh seeds 2796 and 2797 (192);
* false alarms beyond the family: the ten ``beyond`` rows of ``stress_table.py``, seed
  2780 (500 healthy records, seen when ``k`` = 2 was chosen) and fresh seed 2799 (500).

Usage::

    python analysis/decision_tradeoff.py [--figure docs/figures/evaluation/decision_tradeoff.png]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corner_settings import OUT as SCORED
from corner_settings import pool_rows, scored_rows

from damperwatch.detectors.point_margins import pool_margin
from damperwatch.detectors.speed_margins import speed_margin

SETS = {"B11,B12,B21,B22": "B11+B12+B21+B22", "B,B11,B12,B21,B22": "B+B11+B12+B21+B22"}
KS = (0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0)
AT_08 = {"tuning (2770, 2771)": ("tune", "slow"),
         "held out before (2781, 2791, 2792)": ("heldout", "level08_2791", "level08_2792"),
         "fresh (2796, 2797)": ("level08_2796", "level08_2797")}
BEYOND = {"seed 2780": 2780, "fresh seed 2799": 2799}


def pool(points: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lead and standard error per sample and speed [km/h] of the 640 healthy calibration
    records, shape (640,) each (:func:`corner_settings.pool_rows`)."""
    rows = pool_rows(points)
    return tuple(np.array([r[k] for r in rows]) for k in ("lead", "se", "speed_kmh"))


def _beyond(points: str, seed: int) -> list[dict]:
    rows = []
    for path in sorted(SCORED.glob(f"{SETS[points]}_profiled_row-beyond-*-{seed}.json")):
        rows += json.loads(path.read_text())["records"]
    return rows


def rules(points: str) -> list[dict]:
    """Each rule's counts: ``k``, the margin kind, right at 0.8 and false alarms beyond."""
    lead, se, speed = pool(points)
    faulty = {name: [r for w in which for r in scored_rows(SETS[points], "profiled", w)
                     if r["failed"] != "none" and r["level"] == 0.8]
              for name, which in AT_08.items()}
    beyond = {name: _beyond(points, seed) for name, seed in BEYOND.items()}
    out = []
    for k in KS:
        stat = lead - k * se
        flat = pool_margin(stat)
        curve = speed_margin(stat, speed)
        for kind, margin in (("flat", lambda v, f=flat: np.full(np.size(v), f)),
                             ("speed", curve)):
            def fires(rs, margin=margin, k=k):
                s = np.array([r["lead"] - k * r["se"] for r in rs])
                v = np.array([r["speed_kmh"] for r in rs])
                return s > margin(v) if rs else np.zeros(0, bool)

            row = {"k": k, "kind": kind, "flat": flat}
            for name, rs in faulty.items():
                ok = np.array([r["best"] == r["failed"] for r in rs], bool)
                row[name] = (int(np.sum(fires(rs) & ok)), len(rs))
            for name, rs in beyond.items():
                row[name] = (int(np.sum(fires(rs))), len(rs))
            out.append(row)
    return out


def table() -> str:
    lines = []
    for points in SETS:
        lines += [f"### {points}", "",
                  "| k | margin | " + " | ".join(f"right at 0.8, {n}" for n in AT_08)
                  + " | " + " | ".join(f"false alarms beyond, {n}" for n in BEYOND) + " |",
                  "| --- " * (2 + len(AT_08) + len(BEYOND)) + "|"]
        for r in rules(points):
            margin = f"flat {r['flat']:.4f}" if r["kind"] == "flat" else "speed"
            cells = [f"{a}/{b}" if b else "-" for a, b in
                     (r[n] for n in (*AT_08, *BEYOND))]
            lines.append(f"| {r['k']:g} | {margin} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def figure(path: Path) -> None:
    """Right at 0.8 (all held-out records) against beyond-family false alarms (both
    seeds), per point set, the flat and the speed margin at each ``k``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), sharey=True)
    for ax, points in zip(axes, SETS):
        for kind, style in (("flat", "o-"), ("speed", "s--")):
            rs = [r for r in rules(points) if r["kind"] == kind]
            held = [n for n in AT_08 if not n.startswith("tuning")]
            x = [100 * sum(r[n][0] for n in BEYOND) / max(1, sum(r[n][1] for n in BEYOND))
                 for r in rs]
            y = [100 * sum(r[n][0] for n in held) / max(1, sum(r[n][1] for n in held))
                 for r in rs]
            ax.plot(x, y, style, label=f"{kind} margin")
            for r, xi, yi in zip(rs, x, y):
                ax.annotate(f"k={r['k']:g}", (xi, yi), fontsize=7,
                            xytext=(3, -9 if kind == "speed" else 3),
                            textcoords="offset points")
        n_held = sum(rules(points)[0][n][1] for n in AT_08 if not n.startswith("tuning"))
        n_beyond = sum(rules(points)[0][n][1] for n in BEYOND)
        ax.axhline(80.0, color="0.5", lw=0.8, ls=":")
        ax.axvline(1.0, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"{points}", fontsize=10)
        ax.set_xlabel(f"false alarms beyond the family [%] ({n_beyond} healthy records)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        ax.text(0.02, 0.02, f"right at 0.8: {n_held} held-out records", fontsize=8,
                transform=ax.transAxes)
    axes[0].set_ylabel("right damper at 0.8 of c_b [%]")
    fig.suptitle("Kalman bank: lead less k standard errors, margin from the 640-record pool",
                 fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figure", metavar="PNG", help="also draw the trade-off")
    args = ap.parse_args(argv)
    print(table())
    if args.figure:
        figure(Path(args.figure))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
