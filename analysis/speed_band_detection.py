"""Right damper at 0.8 of c_b by running speed: is the shortfall where the track does
not excite the frame's roll and pitch?

The hard conditions' track (ORE B176, as the paper) has no wavelengths below
``wavelength_min`` = 3 m, so at speed V it excites nothing above V / 3 m: 5.6 Hz at
60 km/h.  The frame's roll (6.85 Hz) and pitch (7.50 Hz) modes, where a single
damper's loss shows, are inside that band only above 3 m x 6.85 Hz = 74 km/h and
3 m x 7.50 Hz = 81 km/h (``damperwatch.simulators.modes``).  On seed 2700 the rear
pair B21,B22 found the right damper at <= 0.4 of c_b in 25 of 42 records below 74
km/h and in 197 of 198 above (``analysis/pairs640_heldout.py``); this script asks the
same of the Kalman detector's default point sets at 0.8 of c_b.

Fresh records (seeds 2730, 2731, 2732; never used before): the widened hard conditions
(:func:`~damperwatch.datasets.conditions.widened_specs`, a quarter of the records in
each (fs, length) of ``WIDENED_FORMATS``), every damper at 0.8 of c_b, 3 per damper and
format (48 per band), speeds drawn in 60-74, 74-100 and 100-160 km/h.  Scored with
``KalmanDetector`` at its default settings and tabled margins (``detect``), per record.

Usage::

    nice -n 10 python analysis/speed_band_detection.py [--points B11,B12,B21,B22]
    python analysis/speed_band_detection.py --report
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from scipy.stats import binomtest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stress_table import load_records

from damperwatch.datasets.conditions import widened_specs
from damperwatch.datasets.spec import Range
from damperwatch.detectors.evaluation import truth_table
from damperwatch.detectors.kalman import KalmanDetector

OUT = Path("analysis/output/speed_band_0p8.json")
#: (lowest, highest speed [km/h], seed) of each band.
BANDS = ((60.0, 74.0, 2730), (74.0, 100.0, 2731), (100.0, 160.0, 2732))
LEVEL = 0.8


def band_records(lo: float, hi: float, seed: int, cache: Path) -> list:
    specs = widened_specs(0, 12, seed, speeds=Range(lo, hi), levels=(LEVEL,))
    return load_records(specs, cache, 2)


def score(points: tuple[str, ...], records: list) -> list[dict]:
    det = KalmanDetector(points=points).fit(None)
    truth = truth_table(records)
    out = []
    for i, r in enumerate(records):
        v = det.detect([r])[0]
        out.append({"speed_kmh": float(r.speed_kmh), "fs": float(r.fs),
                    "n_samples": int(r.n_samples), "failed": str(truth["failed"][i]),
                    "damper": v.damper, "remaining": float(v.remaining_fraction)})
    return out


def report(res: dict) -> str:
    rows = ["| points | speeds [km/h] | right damper at 0.8 of c_b | exact 95 % interval |",
            "| --- | --- | --- | --- |"]
    for key, bands in res["points"].items():
        for band, recs in bands.items():
            k = sum(r["damper"] == r["failed"] for r in recs)
            n = len(recs)
            ci = binomtest(k, n).proportion_ci(0.95)  # exact (Clopper-Pearson)
            lo, hi = ci.low, ci.high
            rows.append(f"| {key} | {band} | {k}/{n} ({100 * k / n:.0f} %) | "
                        f"{100 * lo:.0f}-{100 * hi:.0f} % |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default="B11,B12,B21,B22",
                    help="point sets separated by ';' (default the four corners)")
    ap.add_argument("--cache", default="/tmp/sb-cache")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args(argv)
    res = json.loads(OUT.read_text()) if OUT.exists() else {"level": LEVEL, "points": {}}
    if args.report:
        print(report(res))
        return 0
    for pts in args.points.split(";"):
        points = tuple(pts.split(","))
        for lo, hi, seed in BANDS:
            band = f"{lo:g}-{hi:g}"
            if band in res["points"].get(pts, {}):
                continue
            records = band_records(lo, hi, seed, Path(args.cache))
            t0 = time.perf_counter()
            res["points"].setdefault(pts, {})[band] = score(points, records)
            res.setdefault("seeds", {})[band] = seed
            tmp = OUT.with_suffix(".part")
            tmp.write_text(json.dumps(res, indent=1))
            tmp.replace(OUT)
            print(f"{pts} {band} km/h: {len(records)} records, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
    print(report(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
