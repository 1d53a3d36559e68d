"""Would a refinement after the healthy grid remove the beyond rows' one false-alarm bogie
without absorbing 20 % damper losses?  A probe on records already seen, not an evaluation.

The grid (``damperwatch.detectors.healthy_grid``) holds J_btheta at Table 1; the bogie
behind every false alarm of the beyond rows (seed 2803 record 11) has J_btheta +9.1 % and
is clearly healthy at its true c_b, k_b, m_b, J_btheta
(``analysis/output/box_corner_false_alarms_beyond2803.json``).  Two refinements, each
a few more passes of the bank after the 27 centres, every hypothesis keeping its best fit
over all passes (the faults as much as the healthy bogie):

``jb``        J_btheta at -7.5 % and +7.5 % at the healthy bogie's best grid centre (2 passes);
``recentre``  one pass at the healthy bogie's own profiled c_b, k_b, m_b, J_btheta from its
              best grid centre (rounded to ``RECENTRE_STEP``; the recentring the default
              does once from Table 1, here from the grid).

Scored: record 11 and control record 0 of the ``beyond: hard`` row (seed 2803), the
four corners' largest pool values (seed 800/801 records ``POOL``), and the 12 records of
seed 2796 at 0.8 of c_b the grid probe scored (``grid_centred_probe.FAULTY_2796``).
No margin is set here: the statistics say which way each record moves.

Usage::

    nice -n 10 python analysis/grid_refine_probe.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from corner_settings import FAULTS, records
from grid_centred_probe import FAULTY_2796
from stress_table import load_records, row_specs

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.healthy_grid import GRID_CENTRES, GRID_STEP
from damperwatch.detectors.kalman import _COMMON, RECENTRE_STEP, KalmanDetector, _best_fits

CACHE = Path("/tmp/damperwatch-stress-cache")
OUT = Path("analysis/output/grid_refine_probe.json")
#: Pool records (index in the 640-record pool of seeds 800, 801, 810, 811) with the
#: largest statistics under the grid (four corners).
POOL = (37,)


class GridRefined(KalmanDetector):
    """The grid and its two refinements on every record, whatever its default statistic;
    each variant's profile is kept in ``variants`` (a probe, not a detector)."""

    variants: dict

    def _segment_profile(self, y, start, speed_kmh, fs, family=True, grid=False):
        v = self._speed(speed_kmh)
        passes = []
        for centre in GRID_CENTRES:
            c = centre if np.any(centre) else None
            passes.append(self._bank_profile(y, start, speed_kmh, fs,
                                             self._track_profile(y, start, v, fs, family, c),
                                             c))
        out, source = _best_fits([p for p, _ in passes])
        best = passes[source[0]][1].centre
        best = np.zeros(len(_COMMON)) if best is None else np.asarray(best)
        extra = {}
        for name, centres in (
                ("jb", [best + np.array([0, 0, 0, s]) for s in (-GRID_STEP, GRID_STEP)]),
                ("recentre", [np.round(np.round(out.theta[0, _COMMON] / RECENTRE_STEP)
                                       * RECENTRE_STEP, 12) + 0.0])):
            extra[name] = [self._bank_profile(
                y, start, speed_kmh, fs, self._track_profile(y, start, v, fs, family, c), c)
                for c in centres if np.any(c)]
        self.variants = {"grid": self._combined(passes),
                         "jb": self._combined(passes + extra["jb"]),
                         "recentre": self._combined(passes + extra["recentre"]),
                         "both": self._combined(passes + extra["jb"] + extra["recentre"])}
        self.best_centre = best.tolist()
        self.recentre_at = out.theta[0, _COMMON].tolist()
        return self.variants["grid"]


def targets():
    hard = load_records([sp for sp in row_specs("beyond: hard", 50, 0, 2803)
                         if sp.n_records], CACHE, 1)
    yield from (("2803 beyond: hard", i, hard[i]) for i in (11, 0))
    pool = dict(records("pool", CACHE, 0, 1))
    yield from (("pool", i, pool[i]) for i in POOL)
    lv8 = load_records(widened_specs(0, 24, 2796, levels=(0.8,)), CACHE, 1)
    yield from (("2796 at 0.8", i, lv8[i]) for i in FAULTY_2796)


def main() -> int:
    det = GridRefined(margin=0.0).fit(None)
    out = []
    for name, i, rec in targets():
        det._record_profile(rec, True)  # one constant-speed segment: one set of variants
        row = {"records": name, "id": i, "failed": rec.metadata["labels"]["failed"],
               "speed_kmh": float(rec.speed_kmh), "best_centre": det.best_centre,
               "recentre_at": det.recentre_at}
        for key, prof in det.variants.items():
            p = type(prof)(*(np.stack([getattr(prof, f)]) for f in prof.__annotations__))
            lead, se = det._lead_and_se(p)
            cls = det._class_ll(p.ll)
            row[key] = float(lead[0] - 3 * se[0])
            row[f"{key}_best"] = FAULTS[int(np.argmax(cls[0, 1:]))]
        out.append(row)
        print(json.dumps(row), flush=True)
    OUT.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
