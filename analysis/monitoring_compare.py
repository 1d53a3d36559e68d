"""Sequential-test designs side by side on stored monitoring runs (protocol 8).

For each ``monitoring_targets.py`` output and each design: reanalyse the stored
runs (``--reanalyse``: the decision only), write ``<stem>_<design>.json`` next
to ``--out-dir``, and print one line: the false alarms over the stored healthy
runs, the resampled false-alarm rate per 1000 runs (``monitoring_resample.py``)
and per level the histories alarmed within the target (calibrated,
self-referenced) with the histories that alarmed a wrong damper.

Usage::

    python analysis/monitoring_compare.py OUT.json [...] --designs current,bound
        [--out-dir DIR] [-o REPORT.md]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
from pathlib import Path

import monitoring_resample
import monitoring_targets


def reanalyse(src: Path, design: str, out: Path) -> dict:
    """Rerun the decision of ``design`` on the runs stored in ``src``; the new output."""
    d = json.loads(src.read_text())
    run = d["run"]
    args = ["--conditions", run["conditions"], "--vehicle-seed", str(d["vehicle_seed"]),
            "--seed", str(d["seed"]), "--points", ",".join(d["points"]),
            "--levels", ",".join(map(str, d["levels"])),
            "--n-healthy", str(len(d["per_run"]["healthy_remaining"])),
            "--n-calibration", str(d["n_calibration"]),
            "--n-histories", str(len(next(iter(d["delays"].values())))),
            "--length", str(run["length"]), "--fs", str(run["fs"]), "--design", design,
            "--reanalyse", str(src), "-o", str(out)]
    if run.get("changes"):
        args += ["--change", json.dumps(run["changes"])]
    if d["installed_margin"]:
        args.append("--installed-margin")
    with contextlib.redirect_stdout(io.StringIO()):
        monitoring_targets.main(args)
    return json.loads(out.read_text())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outputs", nargs="+", type=Path)
    ap.add_argument("--designs", default="current,bound")
    ap.add_argument("--out-dir", type=Path, default=Path("analysis/output/monitoring_stress"))
    ap.add_argument("--histories", type=int, default=100)
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("-o", "--output", type=Path)
    args = ap.parse_args(argv)
    lines = ["| output | design | false alarms, calibrated / self-referenced | resampled per "
             "1000 runs, calibrated / self-referenced | per level: within target "
             "(calibrated, self-referenced), histories with a wrong alarm |",
             "| --- | --- | --- | --- | --- |"]
    for src in args.outputs:
        for design in args.designs.split(","):
            res = reanalyse(src, design, args.out_dir / f"{src.stem}_{design}.json")
            fa = monitoring_resample.false_alarms(res, design, args.histories, args.runs, 50, 0)
            c = res["conditions"]
            cells = []
            for lv in res["levels"]:
                a, b = (res["summary"][f"{lv}/{k}"] for k in ("calibrated", "self_referenced"))
                cells.append(f"{lv:g}: {a['within_target']}, {b['within_target']} of "
                             f"{a['histories']} (wrong {a['histories_with_wrong_alarms']}, "
                             f"{b['histories_with_wrong_alarms']})")
            rate = [1000 * k / n for k, n in fa.values()]
            lines.append(f"| {src.stem} | {design} | {c['calibrated']['false_alarms']}/"
                         f"{c['calibrated']['n_healthy_runs']} / "
                         f"{c['self-referenced']['false_alarms']}/"
                         f"{c['self-referenced']['n_healthy_runs']} | "
                         f"{rate[0]:.3f} / {rate[1]:.3f} | " + "; ".join(cells) + " |")
            print(lines[-1], flush=True)
    if args.output:
        args.output.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
