"""How far Van Loan's process noise moved the Kalman bank's decision statistic, per record.

The same records (seeds 800, 801 and the held-out 1001) were scored with
``Q = P - F P F'`` (the outputs of ``point_margins.py`` and
``point_margins_heldout.py`` at commit ``OLD``, read from git) and with Van Loan's
``Q`` (the outputs in ``analysis/output`` now).  For every point set scored both
ways: the per-record change of the statistic (median, 95 %, largest, over the
calibration records), the margin of ``margin_rule`` before and after, and, where the
held-out files exist, the largest change on the held-out records and how many
held-out faulty records changed their best fault.

Usage::

    python analysis/point_margins_shift.py [--old 0fcc070] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from damperwatch.detectors.point_margins import margin_rule

OUT = Path("analysis/output")


def _git_json(rev: str, path: str) -> dict | None:
    proc = subprocess.run(["git", "show", f"{rev}:{path}"], capture_output=True, text=True)
    return json.loads(proc.stdout) if proc.returncode == 0 else None


def _new_first() -> dict:
    sets: dict = {}
    for path in [OUT / "point_margins.json", *sorted(OUT.glob("point_margins_part*.json"))]:
        if path.exists():
            sets.update(json.loads(path.read_text())["sets"])
    return sets


def shift(old_rev: str) -> list[dict]:
    """One row per point set scored both ways."""
    old_first = _git_json(old_rev, "analysis/output/point_margins.json")
    if old_first is None:
        sys.exit(f"no analysis/output/point_margins.json at {old_rev}")
    old_first = old_first["sets"]
    rows = []
    for key, new in sorted(_new_first().items(), key=lambda kv: (kv[0].count(","), kv[0])):
        if key not in old_first:
            continue
        o, n = np.array(old_first[key]["statistic"]), np.array(new["statistic"])
        row = {"points": key, "n_160": int(n.size)}
        held_new = OUT / "point_margins_heldout" / f"{key}.json"
        held_old = _git_json(old_rev, f"analysis/output/point_margins_heldout/{key}.json")
        if held_new.exists() and held_old is not None:
            hn = json.loads(held_new.read_text())
            o, n = np.array(held_old["calibration"]), np.array(hn["calibration"])
            d_h = np.abs(np.array(hn["heldout_healthy"]) - np.array(held_old["heldout_healthy"]))
            d_f = np.abs(np.array([r["stat"] for r in hn["heldout_faulty"]])
                         - np.array([r["stat"] for r in held_old["heldout_faulty"]]))
            row.update(heldout_healthy_max=float(d_h.max()), heldout_faulty_max=float(d_f.max()),
                       best_fault_changed=sum(a["best"] != b["best"] for a, b in
                                              zip(held_old["heldout_faulty"],
                                                  hn["heldout_faulty"])),
                       n_heldout=int(d_h.size + d_f.size))
        d = np.abs(n - o)
        row.update(n_calibration=int(n.size), median=float(np.median(d)),
                   q95=float(np.quantile(d, 0.95)), largest=float(d.max()),
                   margin_old=margin_rule(o), margin_new=margin_rule(n))
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="0fcc070", help="commit of the old-Q outputs")
    ap.add_argument("--json", help="also write the rows to this file")
    args = ap.parse_args(argv)
    rows = shift(args.old)
    print("| points | calibration records | per-record change: median / 95 % / largest | "
          "margin old Q | margin Van Loan | held-out: largest change (records), "
          "best fault changed |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        held = (f"{r['heldout_healthy_max']:.1e} healthy, {r['heldout_faulty_max']:.1e} faulty "
                f"({r['n_heldout']}), {r['best_fault_changed']}" if "n_heldout" in r else "-")
        print(f"| {r['points']} | {r['n_calibration']} | {r['median']:.1e} / {r['q95']:.1e} / "
              f"{r['largest']:.1e} | {r['margin_old']:.4f} | {r['margin_new']:.4f} | {held} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"old": args.old, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
