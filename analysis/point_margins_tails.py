"""What drives the healthy tail of the Kalman bank's decision statistic, per point set.

The statistic of a healthy record (best fault's lead over "healthy" per sample, less
three standard errors) spreads ~0.03-0.04 per sample while a record's own standard
error is 0.002 (5 km) to 0.008 (500 m): mostly a systematic misfit of the healthy
family that varies with the record's conditions.  This script joins every stored
statistic (calibration seeds 800, 801, 810, 811; held out seed 1001:
``analysis/output/point_margins_heldout/<set>.json`` and ``point_margins_seed*.json``)
with the conditions its record was drawn with (read back from the cached records'
labels), and reports per point set:

* Spearman's rank correlation of the statistic with every condition (sampling rate,
  samples, duration, speed, speed error, sigma, cross-level, each parameter's mismatch,
  the track reading k_r / 2 k_r, the per-corner tolerances);
* binned means, standard deviations and maxima by speed, cross-level, format and
  track reading, and how over-represented each bin is among the top 5 % (tail share
  over overall share);
* the generalised Pareto shape of the calibration pool's top tenth (below 0: a tail
  lighter than the exponential of ``tail_margin``);
* how much a linear model on what a record carries (speed, log samples) and on every
  condition explains (R^2), and the held-out mean shift before and after it;
* offline replays of candidate rules on the calibration pools with the held-out
  records of seed 1001 (false alarms, right damper by level): the empirical
  ``1 - rate / 2`` point, an exponential peaks-over-threshold tail, a speed-dependent
  margin.

No detector runs: everything is from stored statistics and record labels (seconds).

Usage::

    python analysis/point_margins_tails.py [-o analysis/output/point_margins_tails.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import genpareto, spearmanr

sys.path.insert(0, str(Path(__file__).resolve().parent))
from point_margins import EXTRA_SEEDS, calibration_pool
from stress_table import load_records, row_specs

from damperwatch.datasets.conditions import widened_specs
from damperwatch.detectors.point_margins import margin_rule, pool_margin, tail_margin
from damperwatch.simulators import BogieParameters

OUT = Path("analysis/output")
HELD = OUT / "point_margins_heldout"
#: The four sets of issue 8's tails, then sets whose tails hold (for contrast).
SETS = ("B12,B21", "B,B12", "B,B12,B21", "B,B11,B22", "B,B11", "B,B21", "B,B22", "B11,B22",
        "B11,B21", "B12,B22", "B11,B12", "B21,B22", "B11,B12,B21,B22")
LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)


def conditions(rec) -> dict[str, float]:
    """The draws of one record, from its labels (parameters as fractions off Table 1)."""
    lab = rec.metadata["labels"]
    nominal = BogieParameters()
    out = {"fs": rec.fs, "samples": rec.n_samples,
           "duration": rec.duration - rec.analysis_start,
           "speed": lab["speed_kmh"], "speed_error": lab["speed_kmh"] / lab["true_speed_kmh"] - 1,
           "sigma": lab["sigma"], "cross_level": lab["cross_level"],
           "no_cross_level": float(lab["cross_level"] == 0.0),
           "track_factor": lab["param_track_factor"]}
    for f in dataclasses.fields(nominal):
        if f.name != "track_factor":
            out[f"mismatch_{f.name}"] = lab[f"param_{f.name}"] / getattr(nominal, f.name) - 1
    for c in ("11", "12", "21", "22"):
        out[f"damper_{c}"] = lab[f"damping_{c}"] - 1
        out[f"spring_{c}"] = lab[f"spring_{c}"] - 1
    return out


CACHE = "/tmp/damperwatch-stress-cache"
#: Healthy records per calibration seed (``widened_specs(n, 0, seed)``).
POOL_SIZES = {800: 160, 801: 320, 810: 160, 811: 160}


def pools(seeds) -> dict:
    """Conditions of the healthy records of each seed, in the stored statistics' order,
    and of the held-out records of seed 1001 (healthy, then faulty)."""
    out = {s: [conditions(r) for r in load_records(widened_specs(POOL_SIZES[s], 0, s),
                                                   Path(CACHE), 1)] for s in seeds}
    held = load_records(row_specs("widened", 100, 4, 1000), Path(CACHE), 1)
    out[1001] = [conditions(r) for r in held if r.metadata["labels"]["failed"] == "none"]
    out["1001_faulty"] = [{**conditions(r), "failed": r.metadata["labels"]["failed"],
                           "level": r.metadata["labels"]["level"]}
                          for r in held if r.metadata["labels"]["failed"] != "none"]
    return out


def statistics(key: str) -> tuple[np.ndarray, list[int], np.ndarray, list[dict]]:
    """Calibration pool, the seed of each value, held-out healthy statistic, faulty."""
    cal, seeds = calibration_pool(key, OUT)
    d = json.loads((HELD / f"{key}.json").read_text())
    return cal, seeds, np.array(d["heldout_healthy"]), d["heldout_faulty"]


def _bins(stat: np.ndarray, labels: np.ndarray, top: np.ndarray) -> list[dict]:
    out = []
    for b in dict.fromkeys(labels.tolist()):
        m = labels == b
        out.append({"bin": b, "n": int(m.sum()), "mean": float(stat[m].mean()),
                    "sd": float(stat[m].std(ddof=1)) if m.sum() > 1 else None,
                    "max": float(stat[m].max()),
                    "tail_enrichment": float((top & m).sum() / top.sum() / m.mean())})
    return out


def _design(c: dict[str, np.ndarray], names: list[str]) -> np.ndarray:
    return np.column_stack([np.ones(c["speed"].size)] + [c[n] for n in names])


def diagnose(key: str, pool: dict) -> dict:
    cal, seeds, held, _ = statistics(key)
    rows = [pool[s][i] for s, i in zip(seeds, _indices(seeds))]
    rows_all = rows + pool[1001]
    stat = np.concatenate([cal, held])
    c = {k: np.array([r[k] for r in rows_all]) for k in rows_all[0]}
    c["log_samples_filter"] = np.log(c["duration"] * 100.0)  # the bank runs at 100 Hz
    top = stat >= np.quantile(stat, 0.95)
    rank = []
    for k, v in c.items():
        if np.ptp(v) > 0:
            rho, p = spearmanr(v, stat)
            rank.append({"condition": k, "rho": float(rho), "p": float(p)})
    rank.sort(key=lambda r: -abs(r["rho"]))
    speed_bin = np.array([f"{lo}-{lo + 20} km/h" for lo in
                          (20 * np.clip(c["speed"] // 20, 3, 7)).astype(int)])
    xl_bin = np.where(c["cross_level"] == 0, "none",
                      np.array([f"{0.25 * k:.2f}-{0.25 * (k + 1):.2f} mm" for k in
                                np.clip(c["cross_level"] // 0.25e-3, 0, 3).astype(int)]))
    fmt = np.array([f"{fs:g} Hz" for fs in c["fs"]])
    tf = np.array([f"{t:g} k_r" for t in c["track_factor"]])
    cb = np.array(["c_b < -5 %" if x < -0.05 else "c_b > +5 %" if x > 0.05 else "|c_b| <= 5 %"
                   for x in c["mismatch_c_b"]])
    n_cal = cal.size
    explained = {}
    for name, cols in (("speed", ["speed"]), ("speed, log n", ["speed", "log_samples_filter"]),
                       ("speed, cross-level (true)", ["speed", "cross_level"]),
                       ("every condition", [k for k in c if np.ptp(c[k][:n_cal]) > 0])):
        A = _design({k: v[:n_cal] for k, v in c.items()}, cols)
        beta, *_ = np.linalg.lstsq(A, cal, rcond=None)
        res_cal = cal - A @ beta
        res_held = held - _design({k: v[n_cal:] for k, v in c.items()}, cols) @ beta
        explained[name] = {"r2_calibration": float(1 - res_cal.var() / cal.var()),
                           "residual_sd_calibration": float(res_cal.std(ddof=1)),
                           "residual_sd_heldout": float(res_held.std(ddof=1)),
                           "heldout_mean_shift": float(res_held.mean() - res_cal.mean())}
    u = np.quantile(cal, 0.9)
    shape = float(genpareto.fit(cal[cal > u] - u, floc=0)[0])
    return {
        "n_calibration": int(n_cal), "calibration_seeds": sorted(set(seeds)),
        "pareto_shape_calibration_top_tenth": shape,
        "n_heldout": int(held.size),
        "calibration": {"mean": float(cal.mean()), "sd": float(cal.std(ddof=1))},
        "heldout": {"mean": float(held.mean()), "sd": float(held.std(ddof=1)),
                    "max": float(held.max()),
                    "mean_shift_se": float(np.hypot(held.std(ddof=1) / np.sqrt(held.size),
                                                    cal.std(ddof=1) / np.sqrt(n_cal)))},
        "rank_correlation": rank,
        "by_speed": _bins(stat, speed_bin, top), "by_cross_level": _bins(stat, xl_bin, top),
        "by_fs": _bins(stat, fmt, top), "by_track_reading": _bins(stat, tf, top),
        "by_bogie_damping": _bins(stat, cb, top),
        "linear_models": explained,
        "top_records": [{k: float(c[k][i]) for k in ("speed", "cross_level", "fs", "duration",
                                                    "track_factor", "mismatch_c_b",
                                                    "mismatch_k_b", "mismatch_J_btheta")}
                        | {"statistic": float(stat[i]),
                           "seed": (seeds + [1001] * held.size)[i]}
                        for i in np.argsort(stat)[::-1][:10]],
    }


def _indices(seeds: list[int]) -> list[int]:
    seen: dict[int, int] = {}
    out = []
    for s in seeds:
        out.append(seen.get(s, 0))
        seen[s] = out[-1] + 1
    return out


def replay(key: str, pool: dict, rate: float = 0.01) -> dict:
    """Candidate rules on the calibration pool, replayed on the held-out records of 1001."""
    cal, seeds, held, faulty = statistics(key)
    v_cal = np.array([pool[s][i]["speed"] for s, i in zip(seeds, _indices(seeds))])
    v_held = np.array([r["speed"] for r in pool[1001]])
    v_f = np.array([r["speed"] for r in pool["1001_faulty"]])
    f_stat = np.array([r["stat"] for r in faulty])
    right = np.array([r["best"] == r["failed"] for r in faulty])
    level = np.array([r["level"] for r in faulty])
    x = (v_cal - 110.0) / 50.0
    slope = float(np.polyfit(x, cal, 1)[0])
    rules = {"empirical 1 - rate/2 point": (margin_rule(cal, rate), 0.0),
             "exponential tail over the 90 % point": (tail_margin(cal, rate), 0.0),
             "larger of the two (pool_margin)": (pool_margin(cal, rate), 0.0),
             "speed-dependent (OLS slope), empirical": (
                 margin_rule(cal - slope * x, rate), slope)}
    out = {}
    for name, (m, b) in rules.items():
        def thr(v, m=m, b=b):
            return m + b * (v - 110.0) / 50.0
        out[name] = {"margin_at_110_kmh": float(m), "slope_per_50_kmh": b,
                     "false_alarms": int((held > thr(v_held)).sum()), "n_healthy": int(held.size),
                     "right_damper_pct": [round(100 * float(np.mean(
                         (f_stat > thr(v_f))[level == lv] & right[level == lv]))) for lv in LEVELS],
                     "records_per_level": int((level == 0.0).sum())}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=str(OUT / "point_margins_tails.json"))
    args = ap.parse_args(argv)
    pool = pools((800, *EXTRA_SEEDS))
    out = {"sets": {}, "note": "statistic per sample; top = pooled calibration + held-out "
                               "records at or above their 95 % point"}
    for key in SETS:
        out["sets"][key] = {"diagnosis": diagnose(key, pool), "rules_on_1001": replay(key, pool)}
        d = out["sets"][key]["diagnosis"]
        r = d["rank_correlation"][:4]
        print(f"{key:16s} n={d['n_calibration']}+{d['n_heldout']} "
              + "  ".join(f"{x['condition']} {x['rho']:+.2f}" for x in r), flush=True)
    path = Path(args.output)
    tmp = path.with_suffix(".part")
    tmp.write_text(json.dumps(out, indent=1))
    tmp.replace(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
