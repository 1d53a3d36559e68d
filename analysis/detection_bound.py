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
track factors; then polished per format at that format's fs.  ``--joint``: the
faulty bogie in the family too (joint worst case, and random faulty bogies).
``--extra``: a per-point noise-variance nuisance, low-signal faulty records
(sigma 1.0 mm, no cross-level), random starts, the rear pair at 0.6 / 0.4.
``--verify``: the saddlepoint powers against draws of the exact LLR law.
``--mc``: Monte Carlo on generated 500 m records (Hann-tapered Whittle LLR,
empirical 1 % threshold of 400 healthy records, 200 faulty).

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
    return {
        "kl_01": m.kl_01,
        "kl_10": m.kl_10,
        "var_0": m.var_0,
        "var_1": m.var_1,
        "duration_s": m.duration,
        "power": m.power(alpha),
        "power_gaussian": m.power(alpha, "gaussian"),
    }


def _bound_case(
    points,
    speed,
    damper,
    level,
    family,
    starts,
    seed,
    warm,
    faulty_changes,
    formats=WIDENED_FORMATS,
) -> tuple[dict, np.ndarray]:
    faulty = faulty_model(damper, level, speed, **faulty_changes)
    healthy = RecordModel(speed_kmh=speed, **faulty_changes)
    t0 = time.time()
    fs0, length0 = 200.0, 500.0
    base = least_favourable(
        faulty,
        family,
        fs0,
        analysed_duration(length0, faulty),
        points,
        ALPHA,
        starts=starts,
        seed=seed,
        panel_hz=PANEL_HZ,
        maxiter=80,
        fixed={"speed": 0.0},
        objective="j",
        initial=warm,
    )
    factor = base.member.params.track_factor
    one = replace(family, track_factors=(factor,))
    out = {
        "points": list(points),
        "speed_kmh": speed,
        "damper": damper,
        "level": level,
        "faulty": faulty_changes,
        "track_factor": factor,
        "x_200hz": base.x.tolist(),
        "evaluations": base.evaluations,
        "formats": [],
    }
    for fs, length in formats:
        duration = analysed_duration(length, faulty)
        polished = least_favourable(
            faulty,
            one,
            fs,
            duration,
            points,
            ALPHA,
            starts=1,
            panel_hz=PANEL_HZ,
            maxiter=20,
            fixed={"speed": 0.0},
            objective="j",
            initial=[base.x],
        )
        known = llr_moments(healthy, faulty, fs, duration, points, PANEL_HZ)
        out["formats"].append(
            {
                "fs": fs,
                "length_m": length,
                "duration_s": duration,
                "known": _row(known),
                "least_favourable": _row(polished.moments),
                "x": polished.x.tolist(),
            }
        )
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
        rows.append(
            {
                "speed_factor": 1 + family.speed_error * u,
                "j": m.j_divergence,
                "power": m.power(ALPHA),
            }
        )
    return rows


def _mirror_check(case: dict, family: HealthyFamily) -> dict:
    """Damper 12 (22) against the mirrored member equals damper 11 (21) against its own."""
    points, speed, damper = tuple(case["points"]), case["speed_kmh"], case["damper"]
    fmt = case["formats"][0]
    x = np.array(fmt["x"])
    swap = {"B11": "B12", "B12": "B11", "B21": "B22", "B22": "B21", "B": "B"}
    mirrored_points = tuple(swap[p] for p in points)
    a = llr_moments(
        family.member(x, case["track_factor"], speed),
        faulty_model(damper, case["level"], speed, **case["faulty"]),
        fmt["fs"],
        fmt["duration_s"],
        points,
        PANEL_HZ,
    )
    b = llr_moments(
        family.member(_mirror_x(family, x), case["track_factor"], speed),
        faulty_model(MIRROR[damper], case["level"], speed, **case["faulty"]),
        fmt["fs"],
        fmt["duration_s"],
        mirrored_points,
        PANEL_HZ,
    )
    return {
        "damper": damper,
        "mirror": MIRROR[damper],
        "j": a.j_divergence,
        "j_mirror": b.j_divergence,
    }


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
    ap.add_argument("--mc-case", type=int, default=None, help="only this Monte Carlo case")
    ap.add_argument(
        "--joint",
        action="store_true",
        help="faulty bogie in the family too: worst case and random draws",
    )
    ap.add_argument("--draws", type=int, default=12, help="random faulty bogies per damper")
    ap.add_argument("--skip-grid", action="store_true")
    ap.add_argument(
        "--verify",
        action="store_true",
        help="exact-law Monte Carlo power for the rear pair and the speed scans",
    )
    ap.add_argument(
        "--report",
        action="store_true",
        help="print the markdown tables of an existing output and stop",
    )
    ap.add_argument("-o", "--output", default="analysis/output/detection_bound.json")
    args = ap.parse_args(argv)
    path = Path(args.output)
    result = json.loads(path.read_text()) if path.exists() else {}
    if args.report:
        print(report(result))
        return 0
    result.update(
        {
            "alpha": ALPHA,
            "faulty": FAULTY,
            "panel_hz": PANEL_HZ,
            "formats": [list(f) for f in WIDENED_FORMATS],
        }
    )
    family = HealthyFamily.from_conditions()
    result["family"] = {
        "names": list(family.names),
        "widths": dict(family.widths),
        "track_factors": list(family.track_factors),
        "sigma": family.sigma,
        "cross_level": family.cross_level,
        "speed_error": family.speed_error,
        "noise": [family.noise_abs, family.noise_rel],
    }

    if not args.skip_grid:
        grid = result.setdefault("grid", {})
        for name in args.point_sets:
            points = POINT_SETS[name]
            cases = []
            for damper in DAMPERS:
                warm = []
                for speed in SPEEDS:
                    case, x = _bound_case(
                        points, speed, damper, 0.8, family, args.starts, args.seed, warm, FAULTY
                    )
                    warm = [x]
                    cases.append(case)
                    worst = min(f["least_favourable"]["power"] for f in case["formats"])
                    print(
                        f"{name:12s} {damper} {speed:5.0f} km/h  lowest bound over formats "
                        f"{worst:.4f}  ({case['seconds']:.0f} s)",
                        flush=True,
                    )
                    grid[name] = {"cases": cases}
                    _save(result, path)
            cases[0]["speed_scan"] = _speed_scan(cases[0], family)
            grid[name]["mirror"] = [_mirror_check(c, family) for c in cases[::4]]
            grid[name]["widened_average"] = {
                "known": _widened_average(cases, "known"),
                "least_favourable": _widened_average(cases, "least_favourable"),
                "least_favourable_per_damper": {
                    d: _widened_average([c for c in cases if c["damper"] == d], "least_favourable")
                    for d in DAMPERS
                },
            }
            _save(result, path)

    if args.extra:
        extra = result.setdefault("extra", {})
        points = POINT_SETS["four corners"]
        fmt500 = ((200.0, 500.0),)
        # The realised-RMS noise varies per record: a per-point noise-variance factor
        # within +/-10 % as one more nuisance, at the hardest speed.
        noisy = replace(family, noise_tolerance=0.10)
        rows = []
        for name in ("four corners", "all five"):
            for damper in DAMPERS:
                case, _ = _bound_case(
                    POINT_SETS[name], 60.0, damper, 0.8, noisy, 1, args.seed, [], FAULTY, fmt500
                )
                rows.append(
                    {
                        "points": name,
                        "damper": damper,
                        "speed_kmh": 60.0,
                        **case["formats"][0]["least_favourable"],
                    }
                )
                print(
                    "noise tolerance",
                    name,
                    damper,
                    rows[-1]["power"],
                    rows[-1]["kl_01"] + rows[-1]["kl_10"],
                    flush=True,
                )
                extra["noise_tolerance_10pc"] = rows
                _save(result, path)
        # Low-signal faulty records: sigma 1.0 mm and no cross-level.
        cases = []
        for damper in DAMPERS:
            for speed in SPEEDS:
                case, _ = _bound_case(
                    points,
                    speed,
                    damper,
                    0.8,
                    family,
                    1,
                    args.seed,
                    [],
                    {"sigma": 1.0e-3, "cross_level": 0.0},
                    fmt500,
                )
                cases.append(case)
                print(
                    "sigma 1.0 mm, no cross-level",
                    damper,
                    speed,
                    case["formats"][0]["least_favourable"]["power"],
                    flush=True,
                )
                extra["sigma 1.0 mm, no cross-level"] = cases
                _save(result, path)
        # Random starts: does a second basin give a much lower divergence?
        rows = []
        for damper in DAMPERS:
            speed = 60.0
            faulty = faulty_model(damper, 0.8, speed, **FAULTY)
            duration = analysed_duration(500.0, faulty)
            r = least_favourable(
                faulty,
                family,
                200.0,
                duration,
                points,
                ALPHA,
                starts=3,
                seed=args.seed + 1,
                panel_hz=PANEL_HZ,
                maxiter=80,
                fixed={"speed": 0.0},
                objective="j",
            )
            rows.append(
                {
                    "damper": damper,
                    "speed_kmh": speed,
                    "starts": 3,
                    "j": r.moments.j_divergence,
                    "power": r.power,
                    "x": r.x.tolist(),
                    "track_factor": r.member.params.track_factor,
                }
            )
            print("random starts", damper, speed, rows[-1]["j"], rows[-1]["power"], flush=True)
            extra["random_starts"] = rows
            _save(result, path)
        # Rear pair at 0.6 and 0.4 of c_b (targets 95 % and 99 %).
        for level in (0.6, 0.4):
            cases = []
            for damper in DAMPERS:
                for speed in (60.0, 160.0):
                    case, _ = _bound_case(
                        POINT_SETS["rear pair"],
                        speed,
                        damper,
                        level,
                        family,
                        1,
                        args.seed,
                        [],
                        FAULTY,
                        fmt500,
                    )
                    cases.append(case)
                    print(
                        "rear pair level",
                        level,
                        damper,
                        speed,
                        case["formats"][0]["least_favourable"]["power"],
                        flush=True,
                    )
                    extra[f"rear pair, level {level}"] = cases
                    _save(result, path)

    if args.joint:
        result["joint"] = joint(family, args.seed, args.draws, path, result)
        _save(result, path)

    if args.verify:
        result["verify"] = verify(family, result)
        _save(result, path)

    if args.mc:
        result["monte_carlo"] = monte_carlo(family, result, seed=args.seed, only=args.mc_case)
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
                r, f = least_favourable_pair(
                    damper,
                    0.8,
                    speed,
                    family,
                    fs,
                    duration,
                    points,
                    ALPHA,
                    seed=seed,
                    panel_hz=PANEL_HZ,
                    maxiter=60,
                )
                worst.append(
                    {
                        "points": name,
                        "damper": damper,
                        "speed_kmh": speed,
                        "duration_s": duration,
                        "power": r.power,
                        "power_centres": r.nominal_power,
                        "j": r.moments.j_divergence,
                        "x_healthy": r.x.tolist(),
                        "healthy_track_factor": r.member.params.track_factor,
                        "faulty_damping": list(f.damper.damping),
                        "faulty_params": f.params.to_dict(),
                        "faulty_sigma": f.sigma,
                        "faulty_cross_level": f.cross_level,
                        "seconds": time.time() - t0,
                    }
                )
                print(
                    "joint worst", name, damper, speed, r.power, r.moments.j_divergence, flush=True
                )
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
            r = least_favourable(
                faulty,
                family,
                fs,
                duration,
                points,
                ALPHA,
                starts=1,
                panel_hz=PANEL_HZ,
                maxiter=60,
                fixed={"speed": 0.0},
                objective="j",
            )
            rows.append(
                {
                    "damper": damper,
                    "speed_kmh": speed,
                    "faulty_x": x.tolist(),
                    "faulty_track_factor": factor,
                    "duration_s": duration,
                    "power": r.power,
                    "j": r.moments.j_divergence,
                    "power_against_centre": r.nominal_power,
                }
            )
            print("draw", damper, round(speed), r.power, r.moments.j_divergence, flush=True)
            _save(result, path)
    powers = np.array([r["power"] for r in rows])
    out["draws_summary"] = {
        "n": int(powers.size),
        "mean_power": float(powers.mean()),
        "min_power": float(powers.min()),
        "share_below_0.8": float(np.mean(powers < 0.8)),
    }
    return out


def verify(family: HealthyFamily, result: dict) -> dict:
    """The saddlepoint powers against 20000 draws of the exact Whittle LLR law.

    For every rear-pair grid entry (the only point set whose bound is not 1), and
    for the speed scans (where the saddlepoint is unreliable: band-edge slivers).
    """
    out = {"grid": [], "speed_scan": {}}
    for case in result["grid"]["rear pair"]["cases"]:
        faulty = faulty_model(case["damper"], case["level"], case["speed_kmh"], **case["faulty"])
        for fmt in case["formats"]:
            member = family.member(np.array(fmt["x"]), case["track_factor"], case["speed_kmh"])
            m = llr_moments(
                member, faulty, fmt["fs"], fmt["duration_s"], POINT_SETS["rear pair"], PANEL_HZ
            )
            out["grid"].append(
                {
                    "damper": case["damper"],
                    "speed_kmh": case["speed_kmh"],
                    "fs": fmt["fs"],
                    "saddlepoint": m.power(ALPHA),
                    "monte_carlo": m.power(ALPHA, "monte-carlo"),
                }
            )
    for name, block in result["grid"].items():
        case = block["cases"][0]
        fmt = next(f for f in case["formats"] if f["length_m"] == 500.0)
        faulty = faulty_model(case["damper"], case["level"], case["speed_kmh"], **case["faulty"])
        rows = []
        for u in (-1.0, -0.3, -0.1, -0.03, 0.0, 0.03, 0.1, 0.3, 1.0):
            x = np.array(fmt["x"])
            x[family.names.index("speed")] = u
            m = llr_moments(
                family.member(x, case["track_factor"], case["speed_kmh"]),
                faulty,
                fmt["fs"],
                fmt["duration_s"],
                POINT_SETS[name],
                PANEL_HZ,
            )
            rows.append(
                {
                    "speed_factor": 1 + family.speed_error * u,
                    "j": m.j_divergence,
                    "monte_carlo": m.power(ALPHA, "monte-carlo"),
                }
            )
        out["speed_scan"][name] = {
            "damper": case["damper"],
            "speed_kmh": case["speed_kmh"],
            "rows": rows,
        }
        print("speed scan", name, [round(r["monte_carlo"], 4) for r in rows], flush=True)
    return out


def report(result: dict) -> str:
    """Markdown tables of the grid: lowest bound over dampers per point set, format, speed."""
    lines = []
    for name, block in result.get("grid", {}).items():
        cases = block["cases"]
        speeds = sorted({c["speed_kmh"] for c in cases})
        lines += [
            f"**{name}**: NP power at 1 % against the least-favourable healthy member, "
            f"lowest over dampers {', '.join(DAMPERS)}, and in brackets the J-divergence "
            "[nats] there / with everything known",
            "",
            "| format | T at 60 / 160 km/h [s] | "
            + " | ".join(f"{v:.0f} km/h" for v in speeds)
            + " | known, all speeds |",
            "| --- | --- | " + " | ".join("---" for _ in speeds) + " | --- |",
        ]
        for i, (fs, length) in enumerate(result["formats"]):
            cells, known = [], []
            for v in speeds:
                rows = [c["formats"][i] for c in cases if c["speed_kmh"] == v]
                # The damper of the lowest power, with its own J (least-favourable / known).
                worst = min(rows, key=lambda r: r["least_favourable"]["power"])
                lf, kn = worst["least_favourable"], worst["known"]
                cells.append(
                    f"{lf['power']:.4f} ({lf['kl_01'] + lf['kl_10']:.3g} / "
                    f"{kn['kl_01'] + kn['kl_10']:.3g})"
                )
                known += [r["known"]["power"] for r in rows]
            t = [c["formats"][i]["duration_s"] for c in cases]
            lines.append(
                f"| {fs:.0f} Hz, {length / 1000:g} km | {max(t):.1f} / {min(t):.1f} | "
                + " | ".join(cells)
                + f" | {min(known):.4f} |"
            )
        avg = block.get("widened_average")
        if avg:
            lines += [
                "",
                f"widened-row average: known {avg['known']:.4f}, least-favourable "
                f"{avg['least_favourable']:.4f} (per damper "
                + ", ".join(f"{d}: {p:.4f}" for d, p in avg["least_favourable_per_damper"].items())
                + ")",
            ]
        lines.append("")
    return "\n".join(lines)


def _records(model: RecordModel, n: int, seed: int, fs: float, length: float, points):
    """Records of ``model`` as ``record_for`` makes them (noise from the realised RMS)."""
    from damperwatch.simulators.dofs import POINTS
    from damperwatch.simulators.simulate import simulate
    from damperwatch.simulators.track import TrackSettings

    rows = [POINTS.index(p) for p in points]
    out = []
    for i in range(n):
        track = TrackSettings(
            length=length,
            sigma=model.sigma,
            synthesis="gaussian",
            n_components=None,
            cross_level_sigma=model.cross_level,
        )
        rec = simulate(
            model.speed_kmh,
            model.damper,
            model.params,
            track,
            seed=int(np.random.SeedSequence([seed, i]).generate_state(1)[0]),
            fs=fs,
        )
        rms = np.sqrt(np.mean(rec.analysed() ** 2, axis=1))
        std = np.sqrt(model.noise_abs**2 + (model.noise_rel * rms) ** 2)
        rng = np.random.default_rng([seed, i, 3])
        acc = rec.accelerations + std[:, None] * rng.standard_normal(rec.accelerations.shape)
        start = math.ceil(rec.analysis_start * fs - 1e-9)
        out.append(acc[rows, start:])
    return out


#: FFT bins left out on each side of a band edge: the taper's main lobe carries the
#: in-band power (30-40 dB above the noise) into the first bins past the edge, where
#: the models are noise only (for a 10-nat fault, 7 such bins gave 21.9 nats of a
#: 21.6-nat excess in the mean).
GUARD_BINS = 4


def monte_carlo(
    family: HealthyFamily,
    result: dict,
    seed: int = 0,
    n_healthy: int = 400,
    n_faulty: int = 200,
    only: int | None = None,
) -> list[dict]:
    """Empirical NP power of the Whittle LLR on generated 500 m records at 200 Hz.

    The statistic: Hann-tapered periodogram (a rectangular window leaks the track
    band into the weak directions), bins within :data:`GUARD_BINS` of a band
    edge left out.  Its predicted law: the Whittle sums over the same bins, the
    variances times the taper's ``n sum w^4 / (sum w^2)^2`` (35/18), Gaussian.
    The untapered Whittle NP power of :func:`np_power` is given alongside.
    """
    from scipy.stats import norm

    from damperwatch.detectors.detection_bound import (
        _eigenvalues,
        _moment_densities,
        spectral_matrix,
        whittle_frequencies,
        whittle_llr,
    )

    out = []

    def grid_case(name, damper, speed, length):
        case = next(
            c
            for c in result["grid"][name]["cases"]
            if c["damper"] == damper and c["speed_kmh"] == speed
        )
        fmt = next(f for f in case["formats"] if f["length_m"] == length)
        return fmt["x"], case["track_factor"], fmt["fs"], length

    cases = [
        (
            "rear pair, least-favourable member, damper 11 at 0.8, 100 km/h, 500 m",
            "rear pair",
            100.0,
            0.8,
            *grid_case("rear pair", "11", 100.0, 500.0),
        ),
        (
            "four corners, least-favourable member, damper 11 at 0.8, 60 km/h, 500 m",
            "four corners",
            60.0,
            0.8,
            *grid_case("four corners", "11", 60.0, 500.0),
        ),
        (
            "four corners, everything known, damper 11 at 0.993, 100 km/h, 500 m",
            "four corners",
            100.0,
            0.993,
            None,
            2.0,
            200.0,
            500.0,
        ),
        (
            "four corners, least-favourable member, damper 11 at 0.8, 100 km/h, 500 m",
            "four corners",
            100.0,
            0.8,
            *grid_case("four corners", "11", 100.0, 500.0),
        ),
        (
            "four corners, least-favourable member, damper 11 at 0.8, 60 km/h, 5 km",
            "four corners",
            60.0,
            0.8,
            *grid_case("four corners", "11", 60.0, 5000.0),
        ),
    ]
    for label, point_set, speed, level, x, factor, fs, length in (
        cases if only is None else [cases[only]]
    ):
        points = POINT_SETS[point_set]
        faulty = faulty_model("11", level, speed, **FAULTY)
        healthy = (
            RecordModel(speed_kmh=speed, **FAULTY)
            if x is None
            else family.member(np.array(x), factor, speed)
        )
        t0 = time.time()
        h_rec = _records(healthy, n_healthy, seed * 1000 + 1, fs, length, points)
        f_rec = _records(faulty, n_faulty, seed * 1000 + 2, fs, length, points)
        n = min(r.shape[1] for r in h_rec + f_rec)
        freq = whittle_frequencies(n, fs)
        lo, hi = faulty.band
        guard = GUARD_BINS * fs / n
        use = ~((np.abs(freq - lo) < guard) | (np.abs(freq - hi) < guard))
        s0 = spectral_matrix(freq[use], healthy, fs, points)
        s1 = spectral_matrix(freq[use], faulty, fs, points)
        l0 = np.array([whittle_llr(r[:, :n], fs, s0, s1, use) for r in h_rec])
        l1 = np.array([whittle_llr(r[:, :n], fs, s0, s1, use) for r in f_rec])
        kl01, kl10, v0, v1 = _moment_densities(_eigenvalues(s0, s1)).sum(0)
        inflation = 35.0 / 18.0
        z = norm.isf(ALPHA)
        predicted = norm.sf(
            (-kl01 + math.sqrt(v0 * inflation) * z - kl10) / math.sqrt(v1 * inflation)
        )
        m = llr_moments(healthy, faulty, fs, n / fs, points, PANEL_HZ)
        threshold = np.quantile(l0, 1 - ALPHA)
        row = {
            "case": label,
            "n_healthy": n_healthy,
            "n_faulty": n_faulty,
            "fs": fs,
            "length_m": length,
            "speed_kmh": speed,
            "duration_s": n / fs,
            "bins_used": int(use.sum()),
            "bins_left_out": int((~use).sum()),
            "empirical_power": float(np.mean(l1 > threshold)),
            "empirical_false_alarms_at_threshold": int(np.sum(l0 > threshold)),
            "predicted_power_tapered_statistic": float(predicted),
            "whittle_np_power_saddlepoint": m.power(ALPHA),
            "whittle_np_power_gaussian": m.power(ALPHA, "gaussian"),
            "llr_h0_mean": float(l0.mean()),
            "llr_h0_sd": float(l0.std(ddof=1)),
            "llr_h1_mean": float(l1.mean()),
            "llr_h1_sd": float(l1.std(ddof=1)),
            "theory_h0_mean": float(-kl01),
            "theory_h0_sd": math.sqrt(v0 * inflation),
            "theory_h1_mean": float(kl10),
            "theory_h1_sd": math.sqrt(v1 * inflation),
            "seconds": time.time() - t0,
        }
        print(row, flush=True)
        out.append(row)
    return out


if __name__ == "__main__":
    raise SystemExit(main())
