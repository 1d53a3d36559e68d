"""What the records carry: an upper bound on any detector's right-damper rate at 0.8 of c_b.

For each point set, (fs, length) format of ``WIDENED_FORMATS``, speed and damper,
the Neyman-Pearson power at 1 % false alarms of the Whittle log-likelihood ratio
(:mod:`damperwatch.detectors.detection_bound`):

(a) everything known: Table 1 healthy bogie against Table 1 with the damper at 0.8;
(b) against the least-favourable healthy member of the hard conditions' family
    (``HARD_CONDITIONS``: parameters +/-10 %, J_w +/-30 %, geometry +/-1 %, track
    factor 1 or 2, corners +/-5 %, sigma 1.0-2.2 mm, cross-level 0-1 mm); the
    faulty record is Table 1 (track factor 2), sigma 1.6 mm, cross-level 0.5 mm,
    exact speed.  The healthy member's true speed is held at the faulty one's
    (a speed off by any amount moves the band edge V / 3 m; ``speed_scan`` in the
    output checks that moving it only raises the power);
(c) averaged over the widened row's distribution (speed uniform in 60-160 km/h,
    the four formats equally often), by the trapezoid rule over the speeds computed.

The least-favourable member is found once per (point set, speed, damper) by
L-BFGS-B on the J-divergence rate (independent of the duration), from the box
centre, the previous speed's optimum and ``--starts - 1`` random points, both
track factors; then polished per format at that format's fs.  ``--extra``
adds: random-start checks, the low-signal faulty records (sigma 1.0 mm, no
cross-level) and levels 0.6 / 0.4.  ``--mc`` checks the NP figures by Monte
Carlo on generated 500 m records (Hann-tapered Whittle LLR, empirical 1 %
threshold of the healthy records).

Usage::

    nice -n 10 python analysis/detection_bound.py [--seed 0] [--starts 1] [--extra] [--mc]
        [-o analysis/output/detection_bound.json]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from damperwatch.datasets.conditions import WIDENED_FORMATS
from damperwatch.detectors.detection_bound import (
    HealthyFamily,
    RecordModel,
    analysed_duration,
    faulty_model,
    least_favourable,
    llr_moments,
)

POINT_SETS = {
    "four corners": ("B11", "B12", "B21", "B22"),
    "all five": ("B", "B11", "B12", "B21", "B22"),
    "rear pair": ("B21", "B22"),
}
SPEEDS = (60.0, 100.0, 140.0, 160.0)
DAMPERS = ("11", "21")  # 12 and 22 are their mirror images (checked: "mirror")
ALPHA = 0.01
PANEL_HZ = 0.5  # converged to < 3e-5 relative with the wheelbase windows (module tests)
FAULTY = {"sigma": 1.6e-3, "cross_level": 0.5e-3}
MIRROR = {"11": "12", "12": "11", "21": "22", "22": "21"}


def _mirror_x(family: HealthyFamily, x: np.ndarray) -> np.ndarray:
    """The member seen from the other side: corners jk -> j(3-k)."""
    names = list(family.names)
    out = x.copy()
    for kind in ("damping", "spring"):
        for c in ("11", "21"):
            a, b = names.index(f"{kind}_{c}"), names.index(f"{kind}_{MIRROR[c]}")
            out[a], out[b] = x[b], x[a]
    return out


def _row(m, alpha=ALPHA) -> dict:
    return {"kl_01": m.kl_01, "kl_10": m.kl_10, "var_0": m.var_0, "var_1": m.var_1,
            "duration_s": m.duration, "power": m.power(alpha),
            "power_gaussian": m.power(alpha, "gaussian")}


def _bound_case(points, speed, damper, level, family, starts, seed, warm, faulty_changes,
                formats=WIDENED_FORMATS) -> tuple[dict, np.ndarray]:
    faulty = faulty_model(damper, level, speed, **faulty_changes)
    healthy = RecordModel(speed_kmh=speed, **faulty_changes)
    t0 = time.time()
    fs0, length0 = 200.0, 500.0
    base = least_favourable(faulty, family, fs0, analysed_duration(length0, faulty), points,
                            ALPHA, starts=starts, seed=seed, panel_hz=PANEL_HZ, maxiter=80,
                            fixed={"speed": 0.0}, objective="j", initial=warm)
    factor = base.member.params.track_factor
    one = replace(family, track_factors=(factor,))
    out = {"points": list(points), "speed_kmh": speed, "damper": damper, "level": level,
           "faulty": faulty_changes, "track_factor": factor, "x_200hz": base.x.tolist(),
           "evaluations": base.evaluations, "formats": []}
    for fs, length in formats:
        duration = analysed_duration(length, faulty)
        polished = least_favourable(faulty, one, fs, duration, points, ALPHA, starts=1,
                                    panel_hz=PANEL_HZ, maxiter=20, fixed={"speed": 0.0},
                                    objective="j", initial=[base.x])
        known = llr_moments(healthy, faulty, fs, duration, points, PANEL_HZ)
        out["formats"].append({"fs": fs, "length_m": length, "duration_s": duration,
                               "known": _row(known), "least_favourable": _row(polished.moments),
                               "x": polished.x.tolist()})
    out["seconds"] = time.time() - t0
    return out, base.x


def _speed_scan(case: dict, family: HealthyFamily) -> list[dict]:
    """Power at the least-favourable member with its true speed moved off (500 m format)."""
    points, speed, damper = tuple(case["points"]), case["speed_kmh"], case["damper"]
    faulty = faulty_model(damper, case["level"], speed, **case["faulty"])
    fmt = next(f for f in case["formats"] if f["length_m"] == 500.0)
    x = np.array(fmt["x"])
    k = family.names.index("speed")
    rows = []
    for u in (-1.0, -0.3, -0.1, -0.03, 0.0, 0.03, 0.1, 0.3, 1.0):
        y = x.copy()
        y[k] = u
        member = family.member(y, case["track_factor"], speed)
        m = llr_moments(member, faulty, fmt["fs"], fmt["duration_s"], points, PANEL_HZ)
        rows.append({"speed_factor": 1 + family.speed_error * u, "j": m.j_divergence,
                     "power": m.power(ALPHA)})
    return rows


def _mirror_check(case: dict, family: HealthyFamily) -> dict:
    """Damper 12 (22) against the mirrored member equals damper 11 (21) against its own."""
    points, speed, damper = tuple(case["points"]), case["speed_kmh"], case["damper"]
    fmt = case["formats"][0]
    x = np.array(fmt["x"])
    swap = {"B11": "B12", "B12": "B11", "B21": "B22", "B22": "B21", "B": "B"}
    mirrored_points = tuple(swap[p] for p in points)
    a = llr_moments(family.member(x, case["track_factor"], speed),
                    faulty_model(damper, case["level"], speed, **case["faulty"]),
                    fmt["fs"], fmt["duration_s"], points, PANEL_HZ)
    b = llr_moments(family.member(_mirror_x(family, x), case["track_factor"], speed),
                    faulty_model(MIRROR[damper], case["level"], speed, **case["faulty"]),
                    fmt["fs"], fmt["duration_s"], mirrored_points, PANEL_HZ)
    return {"damper": damper, "mirror": MIRROR[damper], "j": a.j_divergence,
            "j_mirror": b.j_divergence}


def _duration_for(m, power: float) -> float:
    """Shortest duration [s] at which the NP power of these spectra reaches ``power``."""
    from scipy.optimize import brentq

    def gap(t: float) -> float:
        return m.scaled(t).power(ALPHA) - power

    hi = m.duration
    while gap(hi) < 0:
        hi *= 2
    return float(brentq(gap, 1e-6 * hi, hi, xtol=1e-4 * hi))


def _widened_average(cases: list[dict], key: str) -> float:
    """Mean power over speed uniform in 60-160 km/h (trapezoid) and the formats."""
    speeds = sorted({c["speed_kmh"] for c in cases})
    per_speed = []
    for v in speeds:
        rows = [f[key]["power"] for c in cases if c["speed_kmh"] == v for f in c["formats"]]
        per_speed.append(np.mean(rows))
    return float(np.trapezoid(per_speed, speeds) / (speeds[-1] - speeds[0]))


def _save(result: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    ap.add_argument("--starts", type=int, default=1, help="starts per track factor")
    ap.add_argument("--point-sets", nargs="+", default=list(POINT_SETS))
    ap.add_argument("--extra", action="store_true")
    ap.add_argument("--mc", action="store_true")
    ap.add_argument("--joint", action="store_true",
                    help="faulty bogie in the family too: worst case and random draws")
    ap.add_argument("--draws", type=int, default=12, help="random faulty bogies per damper")
    ap.add_argument("--skip-grid", action="store_true")
    ap.add_argument("--report", action="store_true",
                    help="print the markdown tables of an existing output and stop")
    ap.add_argument("-o", "--output", default="analysis/output/detection_bound.json")
    args = ap.parse_args(argv)
    path = Path(args.output)
    result = json.loads(path.read_text()) if path.exists() else {}
    if args.report:
        print(report(result))
        return 0
    result.update({"alpha": ALPHA, "faulty": FAULTY, "panel_hz": PANEL_HZ,
                   "formats": [list(f) for f in WIDENED_FORMATS]})
    family = HealthyFamily.from_conditions()
    result["family"] = {"names": list(family.names), "widths": dict(family.widths),
                        "track_factors": list(family.track_factors), "sigma": family.sigma,
                        "cross_level": family.cross_level, "speed_error": family.speed_error,
                        "noise": [family.noise_abs, family.noise_rel]}

    if not args.skip_grid:
        grid = result.setdefault("grid", {})
        for name in args.point_sets:
            points = POINT_SETS[name]
            cases = []
            for damper in DAMPERS:
                warm = []
                for speed in SPEEDS:
                    case, x = _bound_case(points, speed, damper, 0.8, family, args.starts,
                                          args.seed, warm, FAULTY)
                    warm = [x]
                    cases.append(case)
                    worst = min(f["least_favourable"]["power"] for f in case["formats"])
                    print(f"{name:12s} {damper} {speed:5.0f} km/h  lowest bound over formats "
                          f"{worst:.4f}  ({case['seconds']:.0f} s)", flush=True)
                    grid[name] = {"cases": cases}
                    _save(result, path)
            cases[0]["speed_scan"] = _speed_scan(cases[0], family)
            grid[name]["mirror"] = [_mirror_check(c, family) for c in cases[::4]]
            grid[name]["widened_average"] = {
                "known": _widened_average(cases, "known"),
                "least_favourable": _widened_average(cases, "least_favourable"),
                "least_favourable_per_damper": {
                    d: _widened_average([c for c in cases if c["damper"] == d],
                                        "least_favourable") for d in DAMPERS}}
            _save(result, path)

    if args.extra:
        extra = result.setdefault("extra", {})
        points = POINT_SETS["four corners"]
        fmt500 = ((200.0, 500.0),)
        # Random starts: does a second basin give a much lower divergence?
        rows = []
        for damper in DAMPERS:
            for speed in (100.0, 160.0):
                faulty = faulty_model(damper, 0.8, speed, **FAULTY)
                duration = analysed_duration(500.0, faulty)
                r = least_favourable(faulty, family, 200.0, duration, points, ALPHA, starts=4,
                                     seed=args.seed + 1, panel_hz=PANEL_HZ, maxiter=80,
                                     fixed={"speed": 0.0}, objective="j")
                rows.append({"damper": damper, "speed_kmh": speed, "starts": 4,
                             "j": r.moments.j_divergence, "power": r.power,
                             "x": r.x.tolist(), "track_factor": r.member.params.track_factor})
                print("random starts", damper, speed, rows[-1]["j"], rows[-1]["power"],
                      flush=True)
                extra["random_starts"] = rows
                _save(result, path)
        # Low-signal faulty records: sigma 1.0 mm, and no cross-level at all.
        for label, changes in (("sigma 1.0 mm", {"sigma": 1.0e-3, "cross_level": 0.5e-3}),
                               ("no cross-level", {"sigma": 1.6e-3, "cross_level": 0.0}),
                               ("sigma 1.0 mm, no cross-level",
                                {"sigma": 1.0e-3, "cross_level": 0.0})):
            cases = []
            for damper in DAMPERS:
                for speed in SPEEDS:
                    case, _ = _bound_case(points, speed, damper, 0.8, family, 1, args.seed, [],
                                          changes, fmt500)
                    cases.append(case)
                    print(label, damper, speed, case["formats"][0]["least_favourable"]["power"],
                          flush=True)
                    extra[label] = cases
                    _save(result, path)
        # Record length at which the bound falls to 0.8 (the member's J rate does not
        # depend on T, so its moments scale), and louder sensors (re-optimised).
        grid_cases = result.get("grid", {}).get("four corners", {}).get("cases", [])
        rows = []
        for case in grid_cases:
            fmt = next(f for f in case["formats"] if f["length_m"] == 500.0)
            faulty = faulty_model(case["damper"], 0.8, case["speed_kmh"], **FAULTY)
            member = family.member(np.array(fmt["x"]), case["track_factor"], case["speed_kmh"])
            m = llr_moments(member, faulty, 200.0, fmt["duration_s"], points, PANEL_HZ)
            rows.append({"damper": case["damper"], "speed_kmh": case["speed_kmh"],
                         "seconds_for_0.8": _duration_for(m, 0.8),
                         "metres_for_0.8": _duration_for(m, 0.8) * case["speed_kmh"] / 3.6})
        extra["duration_for_0.8"] = rows
        _save(result, path)
        rows = []
        for noise_abs in (0.1, 0.3, 1.0):
            loud = replace(family, noise_abs=noise_abs)
            for damper in DAMPERS:
                for speed in (100.0,):
                    changes = {**FAULTY, "noise_abs": noise_abs}
                    case, _ = _bound_case(points, speed, damper, 0.8, loud, 1, args.seed, [],
                                          changes, fmt500)
                    rows.append({"noise_abs": noise_abs, "damper": damper, "speed_kmh": speed,
                                 **case["formats"][0]["least_favourable"],
                                 "known_power": case["formats"][0]["known"]["power"]})
                    print("noise", noise_abs, damper, rows[-1]["power"], flush=True)
                    extra["noise"] = rows
                    _save(result, path)
        # Levels 0.6 and 0.4.
        for level in (0.6, 0.4):
            cases = []
            for damper in DAMPERS:
                for speed in (60.0, 160.0):
                    case, _ = _bound_case(points, speed, damper, level, family, 1, args.seed,
                                          [], FAULTY, fmt500)
                    cases.append(case)
                    extra[f"level {level}"] = cases
                    _save(result, path)

    if args.joint:
        result["joint"] = joint(family, args.seed, args.draws, path, result)
        _save(result, path)

    if args.mc:
        result["monte_carlo"] = monte_carlo(family, seed=args.seed)
        _save(result, path)
    print(f"wrote {path}")
    return 0


def joint(family: HealthyFamily, seed: int, draws: int, path: Path, result: dict) -> dict:
    """The faulty bogie anywhere in the family (500 m at 200 Hz, four corners and rear pair).

    ``worst``: joint minimum over both bogies (:func:`least_favourable_pair`).
    ``draws``: faulty bogies drawn as the generator draws them (box uniform, track
    factor 1 or 2, cross-level 0 in a quarter, speed uniform 60-160 km/h), each
    against its own least-favourable healthy member: the mean of their bounds
    bounds the family-average right-damper rate.
    """
    from damperwatch.detectors.detection_bound import least_favourable_pair

    fs, length = 200.0, 500.0
    out = result.setdefault("joint", {"fs": fs, "length_m": length})
    worst = out.setdefault("worst", [])
    for name in ("four corners", "rear pair"):
        points = POINT_SETS[name]
        for damper in DAMPERS:
            for speed in (60.0, 160.0):
                faulty0 = faulty_model(damper, 0.8, speed, **FAULTY)
                duration = analysed_duration(length, faulty0)
                t0 = time.time()
                r, f = least_favourable_pair(damper, 0.8, speed, family, fs, duration, points,
                                             ALPHA, seed=seed, panel_hz=PANEL_HZ, maxiter=60)
                worst.append({"points": name, "damper": damper, "speed_kmh": speed,
                              "duration_s": duration, "power": r.power,
                              "power_centres": r.nominal_power,
                              "j": r.moments.j_divergence, "x_healthy": r.x.tolist(),
                              "healthy_track_factor": r.member.params.track_factor,
                              "faulty_damping": list(f.damper.damping),
                              "faulty_params": f.params.to_dict(), "faulty_sigma": f.sigma,
                              "faulty_cross_level": f.cross_level,
                              "seconds": time.time() - t0})
                print("joint worst", name, damper, speed, r.power, r.moments.j_divergence,
                      flush=True)
                _save(result, path)
    rng = np.random.default_rng(seed + 7)
    rows = out.setdefault("draws", [])
    points = POINT_SETS["four corners"]
    names = family.names
    for damper in DAMPERS:
        for _ in range(draws):
            x = rng.uniform(-1, 1, len(names))
            x[names.index("speed")] = 0.0
            if rng.uniform() < 0.25:  # cross-level exactly 0 in a quarter of the records
                x[names.index("cross_level")] = -1.0
            factor = float(rng.choice(family.track_factors))
            speed = float(rng.uniform(60.0, 160.0))
            faulty = family.faulty_member(x, factor, speed, damper, 0.8)
            duration = analysed_duration(length, faulty)
            r = least_favourable(faulty, family, fs, duration, points, ALPHA, starts=1,
                                 panel_hz=PANEL_HZ, maxiter=60, fixed={"speed": 0.0},
                                 objective="j")
            rows.append({"damper": damper, "speed_kmh": speed, "faulty_x": x.tolist(),
                         "faulty_track_factor": factor, "duration_s": duration,
                         "power": r.power, "j": r.moments.j_divergence,
                         "power_against_centre": r.nominal_power})
            print("draw", damper, round(speed), r.power, r.moments.j_divergence, flush=True)
            _save(result, path)
    powers = np.array([r["power"] for r in rows])
    out["draws_summary"] = {"n": int(powers.size), "mean_power": float(powers.mean()),
                            "min_power": float(powers.min()),
                            "share_below_0.8": float(np.mean(powers < 0.8))}
    return out


def report(result: dict) -> str:
    """Markdown tables of the grid: lowest bound over dampers per point set, format, speed."""
    lines = []
    for name, block in result.get("grid", {}).items():
        cases = block["cases"]
        speeds = sorted({c["speed_kmh"] for c in cases})
        lines += [f"**{name}** (least-favourable healthy member; lowest over dampers "
                  f"{', '.join(DAMPERS)}; J-divergence [nats] in brackets)", "",
                  "| format | T at 60 / 160 km/h [s] | "
                  + " | ".join(f"{v:.0f} km/h" for v in speeds) + " | known (all speeds) |",
                  "| --- | --- | " + " | ".join("---" for _ in speeds) + " | --- |"]
        for i, (fs, length) in enumerate(result["formats"]):
            cells, known = [], []
            for v in speeds:
                rows = [c["formats"][i] for c in cases if c["speed_kmh"] == v]
                worst = min(rows, key=lambda r: r["least_favourable"]["kl_01"]
                            + r["least_favourable"]["kl_10"])
                lf = worst["least_favourable"]
                cells.append(f"{min(r['least_favourable']['power'] for r in rows):.4f} "
                             f"({lf['kl_01'] + lf['kl_10']:.0f})")
                known += [r["known"]["power"] for r in rows]
            t = [c["formats"][i]["duration_s"] for c in cases]
            lines.append(f"| {fs:.0f} Hz, {length / 1000:g} km | {max(t):.1f} / {min(t):.1f} | "
                         + " | ".join(cells) + f" | {min(known):.4f} |")
        avg = block.get("widened_average")
        if avg:
            lines += ["", f"widened-row average: known {avg['known']:.4f}, least-favourable "
                      f"{avg['least_favourable']:.4f} (per damper "
                      + ", ".join(f"{d}: {p:.4f}" for d, p in
                                  avg["least_favourable_per_damper"].items()) + ")"]
        lines.append("")
    return "\n".join(lines)


def _tapered_llr(x: np.ndarray, fs: float, s0_of, s1_of) -> tuple[float, float]:
    """Whittle LLR from the Hann-tapered periodogram, and the taper's variance factor."""
    from scipy.signal.windows import hann

    n = x.shape[1]
    w = hann(n, sym=False)
    spec = np.fft.rfft(x * w, axis=1) / np.sqrt(fs * np.sum(w**2))
    k = np.arange(1, (n - 1) // 2 + 1)
    freq, X = k * fs / n, spec[:, k].T
    s0, s1 = s0_of(freq), s1_of(freq)
    q0 = np.einsum("fi,fij,fj->f", X.conj(), np.linalg.inv(s0), X).real
    q1 = np.einsum("fi,fij,fj->f", X.conj(), np.linalg.inv(s1), X).real
    logdet = np.linalg.slogdet(s0)[1] - np.linalg.slogdet(s1)[1]
    return float(np.sum(logdet - q1 + q0)), float(n * np.sum(w**4) / np.sum(w**2) ** 2)


def _records(model: RecordModel, n: int, seed: int, fs: float, length: float, points):
    """Records of ``model`` exactly as ``record_for`` makes them (noise from the realised RMS)."""
    from damperwatch.simulators.dofs import POINTS
    from damperwatch.simulators.simulate import simulate
    from damperwatch.simulators.track import TrackSettings

    rows = [POINTS.index(p) for p in points]
    out = []
    for i in range(n):
        track = TrackSettings(length=length, sigma=model.sigma, synthesis="gaussian",
                              n_components=None, cross_level_sigma=model.cross_level)
        rec = simulate(model.speed_kmh, model.damper, model.params, track,
                       seed=int(np.random.SeedSequence([seed, i]).generate_state(1)[0]), fs=fs)
        rms = np.sqrt(np.mean(rec.analysed() ** 2, axis=1))
        std = np.sqrt(model.noise_abs**2 + (model.noise_rel * rms) ** 2)
        rng = np.random.default_rng([seed, i, 3])
        acc = rec.accelerations + std[:, None] * rng.standard_normal(rec.accelerations.shape)
        start = math.ceil(rec.analysis_start * fs - 1e-9)
        out.append(acc[rows, start:])
    return out


def monte_carlo(family: HealthyFamily, seed: int = 0, n_healthy: int = 400,
                n_faulty: int = 200) -> list[dict]:
    """Empirical NP power of the Whittle LLR on generated 500 m records at 200 Hz."""
    from scipy.stats import norm

    from damperwatch.detectors.detection_bound import spectral_matrix

    fs, length, speed = 200.0, 500.0, 100.0
    points = POINT_SETS["four corners"]
    out = []
    cases = [("everything known, damper 11 at 0.993", None, 0.993),
             ("least-favourable member, damper 11 at 0.8", "lf", 0.8)]
    for label, which, level in cases:
        faulty = faulty_model("11", level, speed, **FAULTY)
        healthy_x = None
        if which == "lf":
            duration = analysed_duration(length, faulty)
            lf = least_favourable(faulty, family, fs, duration, points, ALPHA, starts=1,
                                  panel_hz=PANEL_HZ, maxiter=80, fixed={"speed": 0.0},
                                  objective="j")
            healthy, healthy_x = lf.member, lf.x.tolist()
        else:
            healthy = RecordModel(speed_kmh=speed, **FAULTY)
        t0 = time.time()
        h_rec = _records(healthy, n_healthy, seed * 1000 + 1, fs, length, points)
        f_rec = _records(faulty, n_faulty, seed * 1000 + 2, fs, length, points)

        def llr(x, h=healthy, f=faulty):
            return _tapered_llr(x, fs, lambda q: spectral_matrix(q, h, fs, points),
                                lambda q: spectral_matrix(q, f, fs, points))

        l0 = np.array([llr(x)[0] for x in h_rec])
        l1 = np.array([llr(x)[0] for x in f_rec])
        inflation = llr(h_rec[0])[1]
        duration = h_rec[0].shape[1] / fs
        m = llr_moments(healthy, faulty, fs, duration, points, PANEL_HZ)
        threshold = np.quantile(l0, 1 - ALPHA)
        # The tapered statistic: the same means, variances times the taper's factor.
        z = norm.isf(ALPHA)
        tapered = norm.sf((m.mean_0 + math.sqrt(m.var_0 * inflation) * z - m.mean_1)
                          / math.sqrt(m.var_1 * inflation))
        row = {"case": label, "n_healthy": n_healthy, "n_faulty": n_faulty, "fs": fs,
               "length_m": length, "speed_kmh": speed, "duration_s": duration,
               "empirical_power": float(np.mean(l1 > threshold)),
               "empirical_false_alarm_at_threshold": float(np.mean(l0 > threshold)),
               "predicted_power_whittle": m.power(ALPHA),
               "predicted_power_whittle_gaussian": m.power(ALPHA, "gaussian"),
               "predicted_power_tapered_gaussian": float(tapered),
               "taper_variance_factor": inflation,
               "llr_h0_mean": float(l0.mean()), "llr_h0_sd": float(l0.std(ddof=1)),
               "llr_h1_mean": float(l1.mean()), "llr_h1_sd": float(l1.std(ddof=1)),
               "theory_mean_0": m.mean_0, "theory_sd_0_tapered": math.sqrt(m.var_0 * inflation),
               "theory_mean_1": m.mean_1, "theory_sd_1_tapered": math.sqrt(m.var_1 * inflation),
               "healthy_x": healthy_x,
               "healthy_track_factor": healthy.params.track_factor,
               "seconds": time.time() - t0}
        print(row, flush=True)
        out.append(row)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
