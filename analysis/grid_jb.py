"""The healthy grid with J_btheta refined at its best centre: scored near the margin.

The candidate (``GridJb``): the bank at the grid's 27 centres, then two more passes at
the healthy bogie's best centre with J_btheta at -7.5 % and +7.5 % of Table 1; every
hypothesis keeps its best fit over the 29 passes (the failed dampers as much as the
healthy bogie).  Lead: ``grid_refine_probe.py`` (seen records: the beyond rows' one
false-alarm bogie 0.087 -> -0.008; the probed 0.8 faults unmoved).

Each record whose default statistic lies in the grid's gate (``GRID_GATE``) is scored
once; the grid's own statistic falls out of the same passes and is stored beside the
candidate's (a check against ``grid_centred_pool.py`` where both exist).  Record sets
as in ``corner_settings.py`` (``pool``, ``pool2``, ``level08_SEED``, ``healthyN_SEED``,
``row:NAME`` with ``--seed``, ``--n-healthy``, ``--n-per-cell``); ``--report`` gives the
candidate's pool margin under the grid's rule and the pre-declared test
(``analysis/output/grid_jb_protocol.md``).  Adopted (5420c5b): ``GridJb`` now runs the
detector's own ``_grid_profile``; the outputs were made by the class's earlier copy of the
same passes (5ddbb87), which the detector reproduces bit for bit.

Usage::

    nice -n 10 python analysis/grid_jb.py --points B11,B12,B21,B22 --records pool
    python analysis/grid_jb.py --report
    nice -n 10 python analysis/grid_jb.py --points B11,B12,B21,B22 --records "row:500 m" \
        --seed 2795 --n-healthy 60 --n-per-cell 2      # each reference row, each set
    python analysis/grid_jb.py --reference
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import binomtest
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corner_settings import FAULTS, records
from grid_centred_heldout import BEYOND, REFERENCE  # the reference rows of seed 2795
from grid_centred_pool import GRID27_MARGINS, default_rows, record_set_cli

from damperwatch.detectors.healthy_grid import GRID_CENTRES, GRID_REFINE, in_grid_gate
from damperwatch.detectors.kalman import KalmanDetector, _Profile
from damperwatch.detectors.point_margins import (
    GRID_POINT_SET_MARGINS,
    POINT_SET_MARGINS,
    pool_margin,
)

OUT = Path("analysis/output/grid_jb")
CORNERS, FIVE = "B11+B12+B21+B22", "B+B11+B12+B21+B22"


class GridJb(KalmanDetector):
    """Every record scored by the grid and by the candidate; ``last`` holds both
    profiles of the last segment scored (a probe class, not a detector)."""

    last: dict
    segments: int = 0

    def _segment_profile(self, y, start, speed_kmh, fs, family=True, grid=False):
        self.segments += 1
        return self._grid_profile(y, start, speed_kmh, fs, family)

    def _combined(self, passes):
        # The detector's own grid (adopted): the 27 centres' combination is kept beside
        # the 29 passes' from the same passes.
        out = super()._combined(passes)
        if len(passes) == len(GRID_CENTRES) + len(GRID_REFINE):
            self.last = {"grid": super()._combined(passes[:len(GRID_CENTRES)]), "jb": out}
        return out


def _stat(det: KalmanDetector, prof: _Profile) -> tuple[float, str]:
    p = _Profile(*(np.stack([getattr(prof, f)]) for f in _Profile.__annotations__))
    lead, se = det._lead_and_se(p)
    return float(lead[0] - 3 * se[0]), FAULTS[int(np.argmax(det._class_ll(p.ll)[0, 1:]))]


def set_name(which: str, seed: int = 0) -> str:
    if which.startswith("row:"):
        slug = "".join(c if c.isalnum() else "-" for c in which[4:]).strip("-")
        return f"row-{slug}-{seed}"
    return which


def path(name: str, tag: str) -> Path:
    return OUT / f"{tag}_{name}.json"


def run(which: str, cache: Path, points: tuple[str, ...], **row) -> None:
    """Score the gated records of ``which`` by the grid and the candidate."""
    tag = "+".join(points)
    name = set_name(which, row.get("seed", 0))
    base = default_rows(name, tag)
    want = {i for i, r in base.items() if in_grid_gate(r["stat"])}
    det = GridJb(points=points, margin=0.0).fit(None)
    out = []
    for i, rec in records(which, cache, 0, 1, **row):
        if i not in want:
            continue
        det.segments = 0
        with threadpool_limits(limits=1, user_api="blas"):
            det._record_profile(rec, True)
        if det.segments != 1:
            raise SystemExit(f"{name}: record {i} was cut into {det.segments} segments; this "
                             "probe keeps one constant-speed segment's profiles")
        g, j = _stat(det, det.last["grid"]), _stat(det, det.last["jb"])
        out.append({"id": i, "failed": rec.metadata["labels"]["failed"],
                    "grid": g[0], "grid_best": g[1], "jb": j[0], "jb_best": j[1]})
        print(json.dumps(out[-1]), flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    path(name, tag).write_text(json.dumps({"records_set": which, "records": out}))


def rows(name: str, tag: str) -> list[dict]:
    """Per record of a set: the default's, the grid's and the candidate's statistic and
    best fault (the default's outside the gate)."""
    base = default_rows(name, tag)
    scored = {r["id"]: r for r in json.loads(path(name, tag).read_text())["records"]}
    out = []
    for i, r in base.items():
        s = scored.get(i)
        if in_grid_gate(r["stat"]) and s is None:
            raise SystemExit(f"{name}: record {i} is in the gate but not scored")
        d = (r["stat"], r.get("best"))  # the pool's stored rows carry no best fault
        out.append({"failed": r["failed"], "level": r.get("level"), "default": d,
                    "grid": (s["grid"], s["grid_best"]) if s else d,
                    "jb": (s["jb"], s["jb_best"]) if s else d})
    return out


def pool_margins(tag: str) -> dict[str, float]:
    """The pool's margin under each rule (scored in the gate, the default elsewhere)."""
    stats = {"grid": [], "jb": []}
    for which in ("pool", "pool2"):
        for r in rows(which, tag):
            for k in stats:
                stats[k].append(r[k][0])
    return {k: pool_margin(np.array(v)) for k, v in stats.items()}


def report() -> str:
    lines = []
    for tag in (CORNERS, FIVE):
        if not path("pool2", tag).exists():
            continue
        m = pool_margins(tag)
        key = tuple(tag.split("+"))
        lines.append(f"{tag}: pool of 640 margin grid {m['grid']:.4f} (tabled "
                     f"{GRID27_MARGINS[key]:.4f}), candidate {m['jb']:.4f} (tabled since "
                     f"adopted {GRID_POINT_SET_MARGINS[key]:.4f})")
        for label, names in PROTOCOL:
            present = [n for n in names if path(n, tag).exists()]
            if not present:
                continue
            count = {"grid": [0, 0], "jb": [0, 0]}
            for n in present:
                for r in rows(n, tag):
                    for k in count:
                        s, b = r[k]
                        if r["failed"] == "none":
                            count[k][0] += s > m[k]
                        else:
                            count[k][0] += s > m[k] and b == r["failed"]
                        count[k][1] += 1
            what = "right" if label.startswith("(b)") else "false alarms"
            lo = ""
            if label.startswith("(b)"):
                k, n = count["jb"]
                ci = binomtest(k, n).proportion_ci(method="exact")
                lo = f" (candidate interval {ci.low:.1%}-{ci.high:.1%})"
            lines.append(f"  {label}: {what} grid {count['grid'][0]}/{count['grid'][1]}, "
                         f"candidate {count['jb'][0]}/{count['jb'][1]}{lo}"
                         f" [{len(present)} of {len(names)} sets scored]")
    return "\n".join(lines)


def reference_report() -> str:
    """Markdown: the reference rows of seed 2795, default (no grid), grid and refined grid
    (the installed default), each at its own margin: right damper per level, false alarms.
    Held out for the grid and the refinement (scored by the refined grid on 25 Dec, after
    its adoption), but the mismatch-10 % row's healthy records, which the grid's probe saw."""
    lines = []
    for tag in (CORNERS, FIVE):
        key = tuple(tag.split("+"))
        margins = {"default": POINT_SET_MARGINS[key], "grid": GRID27_MARGINS[key],
                   "jb": GRID_POINT_SET_MARGINS[key]}
        lines += [f"{tag.replace('+', ',')}: margins " + ", ".join(
                      f"{k} {m:.4f}" for k, m in margins.items()), "",
                  "| row (seed 2795) | gated | right at 0 / 0.2 / 0.4 / 0.6 / 0.8: default | grid "
                  "| refined grid | false alarms: default | grid | refined grid |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        total = {k: [0, 0, 0] for k in margins}  # right at 0.8, false alarms, healthy
        for row in REFERENCE:
            name = set_name("row:" + row, 2795)
            if not path(name, tag).exists():
                lines.append(f"| {row} | not scored | | | | | | |")
                continue
            rs = rows(name, tag)
            gated = sum(in_grid_gate(r["default"][0]) for r in rs)
            right, fa = [], []
            for k, m in margins.items():
                f = [r for r in rs if r["failed"] != "none"]
                per = [sum(r[k][0] > m and r[k][1] == r["failed"] for r in f
                           if abs(r["level"] - lv) < 1e-9) for lv in (0.0, 0.2, 0.4, 0.6, 0.8)]
                h = [r for r in rs if r["failed"] == "none"]
                n_fa = sum(r[k][0] > m for r in h)
                total[k][0] += per[-1]
                total[k][1] += n_fa
                total[k][2] += len(h)
                right.append(" / ".join(map(str, per)) + f" of {len(f) // 5}")
                fa.append(f"{n_fa}/{len(h)}")
            lines.append(f"| {row} | {gated} | {' | '.join(right)} | {' | '.join(fa)} |")
        lines.append("| all rows | | " + " | ".join(f"{t[0]} at 0.8" for t in total.values())
                     + " | " + " | ".join(f"{t[1]}/{t[2]}" for t in total.values()) + " |")
        lines.append("")
    return "\n".join(lines)


#: The pre-declared test's sets (``analysis/output/grid_jb_protocol.md``).
PROTOCOL = [("(a) widened, 300 healthy, seed 2806", ["healthy300_2806"]),
            ("(b) widened, 96 at 0.8 of c_b, seed 2807", ["level08_2807"]),
            ("(c) mismatch 10 %, 60 healthy, seed 2808", ["row-mismatch-10-2808"]),
            ("(d) ten beyond rows, 50 healthy each, seed 2809",
             [set_name("row:" + r, 2809) for r in BEYOND])]


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if "--reference" in argv:  # the reference rows of seed 2795 under all three rules
        text = reference_report()
        print(text)
        (OUT / "reference_2795.md").write_text(text + "\n")
        return 0
    args, row = record_set_cli(__doc__, argv)
    if args.report:
        text = report()
        print(text)
        (OUT / "report.txt").write_text(text + "\n")
        return 0
    run(args.records, Path(args.cache), tuple(args.points.split(",")), **row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
