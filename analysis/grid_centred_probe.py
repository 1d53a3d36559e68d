"""Does a global search of the healthy bogie's common terms remove the in-box false alarms
without absorbing 20 % damper losses?  A probe on a few records, not an evaluation.

``box_corner_false_alarms.py`` found that the four in-box false alarms of the four corners
(seeds 2795 and 2798) are clearly healthy at the bogie's true c_b, k_b, m_b and J_btheta,
and that the bank's one linear profile about Table 1 finds those terms far from the truth.
Here the bank runs at every centre of a grid over the box (c_b, k_b and m_b each at
-7.5, 0, +7.5 %; J_btheta at Table 1: 27 centres, each with its own track profile), every
hypothesis keeping its best fit over all of them (the faults as much as the healthy
bogie).  Scored: those four records, two healthy controls, and 12 records of seed 2796
with one damper at 0.8 of c_b that the default finds with a statistic of 0.015-0.1 (the
ones a wider healthy search would absorb first).  Margin 0.0145 throughout; no margin is
set here, so the counts say only which way each record moves.

Usage::

    nice -n 10 python analysis/grid_centred_probe.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_table import load_records, row_specs

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import KalmanDetector

CACHE = Path("/tmp/damperwatch-stress-cache")
FAULTY_2796 = (54, 69, 95, 16, 64, 4, 94, 85, 7, 53, 75, 12)


class GridCentred(KalmanDetector):
    """Every record scored by the healthy grid (``KalmanDetector._grid_profile``, which
    this probe's own loop over the 27 centres became, bit for bit), whatever its default
    statistic: a probe, not a detector."""

    def _segment_profile(self, y, start, speed_kmh, fs, family=True, grid=False):
        return self._grid_profile(y, start, speed_kmh, fs, family)


def main() -> int:
    m10 = load_records([sp for sp in row_specs("mismatch 10 %", 60, 2, 2795) if sp.n_records],
                       CACHE, 1)
    wid = load_records(widened_specs(300, 0, 2798), CACHE, 1)
    lv8 = load_records(widened_specs(0, 24, 2796, levels=(0.8,)), CACHE, 1)
    targets = ([("2795 mismatch 10 %", i, m10[i]) for i in (21, 47, 3)]
               + [("2798 widened", i, wid[i]) for i in (19, 231, 0)]
               + [("2796 at 0.8", i, lv8[i]) for i in FAULTY_2796])
    default, grid = KalmanDetector(healthy_grid=False).fit(None), GridCentred().fit(None)
    out = []
    for name, i, rec in targets:
        row = {"records": name, "id": i, "failed": rec.metadata["labels"]["failed"],
               "speed_kmh": float(rec.speed_kmh)}
        for tag, det in (("default", default), ("grid", grid)):
            row[tag] = float(det.decision_statistic([rec])[0])
            row[f"{tag}_damper"] = str(det.predict([rec])[0])
        out.append(row)
        print(json.dumps(row), flush=True)
    Path("analysis/output/grid_centred_probe.json").write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
