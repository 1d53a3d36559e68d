"""Why do a few healthy bogies inside the item-1 box raise the four corners' alarm?

The false alarms of the current default on fresh seeds 2795 (row "mismatch 10 %",
records 21 and 47) and 2798 (widened, records 19 and 231) are bogies with c_b 8-10 %
below Table 1 and other parameters well off.  The bank profiles the corners' damping and
stiffness, c_b, k_b, m_b and J_btheta (``NUISANCE``) but not the rest (m_w, m_r, J_bphi,
J_w, k_r, c_r, k_H, the track factor).  Each record is scored again with the bank built
at a bogie that has some of the record's true parameters (the rest Table 1):

``table 1``      the default (the bank at Table 1);
``profiled``     the true values of the profiled parameters only (c_b, k_b, m_b, J_btheta);
``unprofiled``   the true values of every parameter the bank does not profile;
``all``          every true parameter (the corners' own tolerances still profiled).

The statistic is printed against the point set's margin.  ``recentred`` is the default
bank with the relinearisation iterated: after the second pass, the bank is centred again
at the bogie the last pass's healthy profile found (its common terms relative to Table 1,
rounded to ``RECENTRE_STEP``), up to ``MAX_PASSES`` passes, until the centre stops moving;
the centres are printed.  A diagnosis, not a tuning: nothing here sets a default.

``--targets beyond2803`` scores instead the one healthy bogie behind every false alarm of
the ``beyond`` rows of seed 2803 under the healthy grid (record 11, in its ``hard`` row),
the bank without the grid throughout.

Usage::

    nice -n 10 python analysis/box_corner_false_alarms.py [--targets beyond2803]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import ClassVar

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np
from stress_table import load_records, row_specs

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.kalman import (
    _COMMON,
    RECENTRE_STEP,
    KalmanDetector,
)
from damperwatch.simulators.parameters import BogieParameters

CACHE = Path("/tmp/damperwatch-stress-cache")
PROFILED = ("c_b", "k_b", "m_b", "J_btheta")
CASES = {"table 1": (), "profiled": PROFILED}
MAX_PASSES = 4


class Recentred(KalmanDetector):
    """The default bank, its relinearisation iterated (a probe, not a detector)."""

    centres: ClassVar[list] = []

    def _segment_profile(self, y, start, speed_kmh, fs, family=True, grid=False):
        track = self._track_profile(y, start, self._speed(speed_kmh), fs, family)
        passes = [self._bank_profile(y, start, speed_kmh, fs, track, None)]
        centre = np.zeros(len(_COMMON))
        for _ in range(MAX_PASSES - 1):
            prof = passes[-1][0]
            total = (1 + centre) * (1 + prof.theta[0, _COMMON]) - 1
            new = np.round(np.round(total / RECENTRE_STEP) * RECENTRE_STEP, 12) + 0.0
            if np.array_equal(new, centre):
                break
            centre = new
            self.centres.append(centre.tolist())
            second = self._track_profile(y, start, self._speed(speed_kmh), fs, family, centre)
            passes.append(self._bank_profile(y, start, speed_kmh, fs, second, centre))
            if second[0] != track[0]:  # the default's profiled second-pass delay
                held = self._track_profile(y, start, self._speed(speed_kmh), fs, family,
                                           centre, delay=track[0])
                alt = self._bank_profile(y, start, speed_kmh, fs, held, centre)
                if alt[0].ll[0] > passes[-1][0].ll[0]:
                    passes[-1] = alt
        return self._combined(passes)


def _true_params(labels: dict) -> dict[str, float]:
    nominal = dataclasses.asdict(BogieParameters())
    return {k[6:]: float(v) for k, v in labels.items()
            if k.startswith("param_") and k[6:] in nominal}


def _row(name: str, n_healthy: int, seed: int):
    return lambda: load_records([sp for sp in row_specs(name, n_healthy, 0, seed)
                                 if sp.n_records], CACHE, 1)


#: (name, records, ids) per ``--targets`` choice, and its output file.
TARGETS = {
    "box": ([("mismatch 10 %, seed 2795", lambda: load_records(
                [sp for sp in row_specs("mismatch 10 %", 60, 2, 2795) if sp.n_records],
                CACHE, 1), (21, 47, 3)),
             ("widened, seed 2798", lambda: load_records(widened_specs(300, 0, 2798),
                                                         CACHE, 1), (19, 231, 0))],
            "box_corner_false_alarms.json"),
    "beyond2803": ([("beyond: hard, seed 2803", _row("beyond: hard", 50, 2803), (11, 0))],
                   "box_corner_false_alarms_beyond2803.json"),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", choices=tuple(TARGETS), default="box")
    targets, filename = TARGETS[ap.parse_args(argv).targets]
    out = []
    for name, load, ids in targets:
        recs = load()
        for i in ids:
            rec = recs[i]
            true = _true_params(rec.metadata["labels"])
            unprofiled = tuple(k for k in true if k not in PROFILED)
            cases = {**CASES, "unprofiled": unprofiled, "all": tuple(true)}
            row = {"records": name, "id": i, "speed_kmh": float(rec.speed_kmh)}
            for case, names in cases.items():
                params = BogieParameters(**{k: true[k] for k in names}) if names else None
                det = KalmanDetector(params=params, healthy_grid=False).fit(None)
                stat = float(det.decision_statistic([rec])[0])
                row[case] = stat
                row["margin"] = det.margin_
            Recentred.centres = []
            row["recentred"] = float(Recentred(healthy_grid=False).fit(None)
                                     .decision_statistic([rec])[0])
            row["centres"] = Recentred.centres
            row["true_profiled"] = [true[k] / getattr(BogieParameters(), k) - 1 for k in PROFILED]
            out.append(row)
            print(json.dumps(row), flush=True)
    Path("analysis/output", filename).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
