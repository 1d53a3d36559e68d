"""Which bogie fits healthy records best, seen from B21,B22 and from the four corners.

Protocol 6 (``b2pair_calibrated.py``) found the B21,B22 healthy profile at the edges of
its box (k_b -10 %, m_b +10 %) on every calibration run, whatever the bogie.  Is that
the profile's linearisation, or does the exact likelihood prefer that bogie?  This
scores protocol 6's bogie 0 (seed 2821), its first ``--records`` calibration runs, with
the bank held at each candidate bogie (``mismatch = 0``: no bogie profile, the corners
and the track profiled as installed) and sums the healthy hypothesis's log-likelihood:

* ``table1``, ``truth4`` (the bogie's own c_b, k_b, m_b, J_btheta, the rest Table 1),
  ``truth_all`` (every parameter its own), and k_b -10 % / m_b +10 % of Table 1, the same
  of ``truth4``, and -20 % / +20 % of ``truth4``;
* the end of the elliptic bank's identification on this bogie (``b2pair_identify.py
  elliptic 0 6``);
* for B21,B22 with its installed settings, for B21,B22 with the elliptic band limit
  (``lowpass="elliptic"``), and for the four corners.

Usage::

    nice -n 10 python analysis/b2pair_bogie_fit.py [--records 12]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import b2pair_calibrated as bc

from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.simulators.parameters import BogieParameters

OUT = Path("analysis/output/b2pair_calibrated/bogie_fit.json")
ELLIPTIC_END = {"c_b": 1.352, "k_b": 0.506, "m_b": 0.87, "J_btheta": 1.55}
BANKS = {"B21,B22": (("B21", "B22"), {}),
         "B21,B22 elliptic": (("B21", "B22"), {"lowpass": "elliptic"}),
         "four corners": (("B11", "B12", "B21", "B22"), {})}


def healthy_ll(points, params: BogieParameters, records, **settings) -> float:
    """The healthy hypothesis's log-likelihood summed over ``records``, the bank held at
    ``params`` (``mismatch = 0``; corners and track profiled as installed)."""
    det = KalmanDetector(points=points, params=params, mismatch=0.0, **settings).fit(None)
    healthy = list(det.hypothesis_labels_).index("none")
    return float(det._scan(records).ll[:, healthy].sum())


def candidates(bogie: BogieParameters) -> dict[str, BogieParameters]:
    t1 = BogieParameters()
    truth4 = t1.with_changes(**{n: getattr(bogie, n) for n in ("c_b", "k_b", "m_b", "J_btheta")})
    return {"table1": t1, "truth4": truth4, "truth_all": bogie,
            "k_b -10 %, m_b +10 % of table1": t1.with_changes(k_b=t1.k_b * 0.9,
                                                             m_b=t1.m_b * 1.1),
            "k_b -10 %, m_b +10 % of truth4": truth4.with_changes(k_b=truth4.k_b * 0.9,
                                                                 m_b=truth4.m_b * 1.1),
            "k_b -20 %, m_b +20 % of truth4": truth4.with_changes(k_b=truth4.k_b * 0.8,
                                                                 m_b=truth4.m_b * 1.2),
            # where the elliptic bank's identification ended on bogie 2821 after six
            # steps (identify_elliptic_bogie0.txt), relative to the truth
            "elliptic identification's end": truth4.with_changes(
                **{n: getattr(truth4, n) * f for n, f in ELLIPTIC_END.items()})}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=12)
    ap.add_argument("--bogie", type=int, default=0)
    args = ap.parse_args(argv)
    bogie, calibration, _ = bc.bogie_records(args.bogie)
    records = calibration[:args.records]
    out = {"bogie_seed": bc.SEED + args.bogie, "records": len(records), "banks": {}}
    for bank, (points, settings) in BANKS.items():
        sums = {}
        for name, params in candidates(bogie).items():
            sums[name] = healthy_ll(points, params, records, **settings)
            print(f"{bank:18s} {name:32s} {sums[name]:12.1f}", flush=True)
        out["banks"][bank] = sums
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
