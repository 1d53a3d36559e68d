"""The held-out sets of the protocol's addendum 2 through the public detector: does
``KalmanDetector`` at its defaults give what the analysis replayed, and how well does it
say how badly the damper failed?

``grid_centred_heldout.py`` decides offline, from each record's stored default statistic
and, in the gate, its grid statistic (``grid_centred_pool.py``).  This script runs the
installed detector instead (``KalmanDetector(points=...).detect``, the grid on, the point
set's own margin), on the same records, and reports per record set: right damper, false
alarms, how many verdicts differ from the offline replay (there should be none), and the
severity error |estimated - true remaining fraction| where the damper is named right.

Its outputs (``analysis/output/grid_api_check/``) were made at c6ae35f, when the default
was the 27-centre grid on margins ``GRID27_MARGINS``; since the refining passes were
adopted the installed detector adds them, and the replay here is still the 27 centres', so
a verdict the refinement moves would show as a difference.

Usage::

    nice -n 10 python analysis/grid_api_check.py --points B11,B12,B21,B22 \
        --records level08_2804 healthy300_2805
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corner_settings import records
from grid_centred_heldout import verdicts
from grid_centred_pool import GRID27_MARGINS

from damperwatch.detectors.evaluation import _remaining, record_labels
from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_margins import point_set_key

OUT = Path("analysis/output/grid_api_check")


def check(which: str, points: tuple[str, ...], cache: Path) -> dict:
    """Score the record set ``which`` with the default detector on ``points``."""
    tag = "+".join(points)
    offline = verdicts(which, tag)
    margin = GRID27_MARGINS[point_set_key(points)]
    det = KalmanDetector(points=points).fit(None)
    rows = []
    for i, rec in records(which, cache, 0, 1):
        d = det.detect([rec])[0]
        lab = record_labels(rec)
        stat, best = offline[i]["grid"]
        replay = best if stat > margin else "none"
        rows.append({"id": i, "failed": lab["failed"], "level": lab.get("level"),
                     "remaining": _remaining(lab["failed"], lab),
                     "damper": d.damper, "estimate": d.remaining_fraction,
                     "replay": replay})
        print(json.dumps(rows[-1]), flush=True)
    healthy = [r for r in rows if r["failed"] == "none"]
    faulty = [r for r in rows if r["failed"] != "none"]
    right = [r for r in faulty if r["damper"] == r["failed"]]
    err = [abs(r["estimate"] - r["remaining"]) for r in right]
    return {"records_set": which, "points": list(points), "margin": margin,
            "n_records": len(rows),
            "false_alarms": sum(r["damper"] != "none" for r in healthy),
            "n_healthy": len(healthy), "right": len(right), "n_faulty": len(faulty),
            "severity_mae": float(np.mean(err)) if err else None,
            "severity_max": float(np.max(err)) if err else None,
            "differ_from_replay": [r["id"] for r in rows if r["damper"] != r["replay"]],
            "records": rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default="B11,B12,B21,B22")
    ap.add_argument("--records", nargs="+", default=["level08_2804", "healthy300_2805"])
    ap.add_argument("--cache", default="/tmp/damperwatch-stress-cache")
    args = ap.parse_args(argv)
    points = tuple(args.points.split(","))
    OUT.mkdir(parents=True, exist_ok=True)
    for which in args.records:
        res = check(which, points, Path(args.cache))
        (OUT / f"{'+'.join(points)}_{which}.json").write_text(json.dumps(res))
        summary = {k: v for k, v in res.items() if k != "records"}
        print(json.dumps(summary), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
