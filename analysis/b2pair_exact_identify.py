"""The bogie that maximises the exact healthy likelihood of bogie 2821's runs, from B21,B22.

``b2pair_identify.py`` follows the bank's linearised profile and runs off.  Here the
four terms ``calibrate`` identifies (c_b, k_b, m_b, J_btheta) are searched directly:
``scipy.optimize.minimize(method="Powell")`` over their log-ratios to Table 1 within
+/-15 %, the objective the healthy hypothesis's log-likelihood summed over the first
``--records`` calibration runs, the bank held at each bogie (``mismatch = 0``; corners
and track profiled as installed), ``--lowpass`` as given.  Prints each evaluation and
the optimum against the truth; writes
``analysis/output/b2pair_calibrated/exact_identify_{lowpass}.json``.

Usage::

    nice -n 10 python analysis/b2pair_exact_identify.py [--lowpass elliptic] [--records 12]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parent))
import b2pair_calibrated as bc
from b2pair_bogie_fit import healthy_ll

from damperwatch.simulators.parameters import BogieParameters

TERMS = ("c_b", "k_b", "m_b", "J_btheta")
BOUND = np.log(1.15)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lowpass", default="butterworth", choices=["butterworth", "elliptic"])
    ap.add_argument("--records", type=int, default=12)
    ap.add_argument("--maxfev", type=int, default=120)
    args = ap.parse_args(argv)
    bogie, calibration, _ = bc.bogie_records(0)
    records = calibration[:args.records]
    t1 = BogieParameters()
    trail = []

    def neg_ll(u: np.ndarray) -> float:
        p = t1.with_changes(**{n: getattr(t1, n) * float(np.exp(v)) for n, v in zip(TERMS, u)})
        ll = healthy_ll(bc.POINTS, p, records, lowpass=args.lowpass)
        trail.append({"ratio_to_table1": np.exp(u).tolist(), "ll": ll})
        print(len(trail), np.round(np.exp(u), 4).tolist(), round(ll, 1), flush=True)
        return -ll

    res = minimize(neg_ll, np.zeros(4), method="Powell", bounds=[(-BOUND, BOUND)] * 4,
                   options={"maxfev": args.maxfev, "xtol": 1e-3, "ftol": 1e-6})
    best = np.exp(res.x)
    truth = np.array([getattr(bogie, n) / getattr(t1, n) for n in TERMS])
    out = {"lowpass": args.lowpass, "records": len(records), "bogie_seed": bc.SEED,
           "optimum_ratio_to_table1": dict(zip(TERMS, best.tolist())),
           "truth_ratio_to_table1": dict(zip(TERMS, truth.tolist())),
           "optimum_over_truth": dict(zip(TERMS, (best / truth).tolist())),
           "ll_optimum": -float(res.fun), "evaluations": len(trail), "trail": trail}
    print(json.dumps({k: v for k, v in out.items() if k != "trail"}, indent=1))
    path = Path(f"analysis/output/b2pair_calibrated/exact_identify_{args.lowpass}.json")
    path.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
