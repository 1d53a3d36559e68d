"""Which two frame points separate the four dampers best?  (RMS detector study)

For every pair of the five reference points, at speeds 60-160 km/h, the
closed-form band mean squares of each true state (damper 11/12/21/22 keeping
0.0/0.2/0.4/0.6/0.8 of c_b) are scored by :class:`RMSDetector` against every
hypothesis of the other classes (the nominal bogie and the other three dampers
at any level), after the detector has fitted the track intensities out.  The
true state is given a track of sigma 2.5 mm and cross-level 0.8 mm while the
references are at 1 mm: the distances are then those a detector sees on a line
of unknown quality.

The separation of a cell is ``d = sqrt(min chi^2)`` over the wrong-class
hypotheses, in units of the detector's own noise model (finite 2 km record,
+/-5 % tolerances, 2 % model error): ``Phi(-d / 2)`` is roughly the rate at which
the nearest wrong class wins.  A pair's score is that rate averaged over all
cells; the best pair has the lowest.  Run twice: with the default wavelength
bands, and with one broadband RMS per point (the paper's plain RMS).

Usage::

    python analysis/choose_points.py [-o analysis/output]

Writes ``choose_points.json`` and ``choose_points.png`` there and prints a table.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np
import scipy.stats

from damperwatch.detectors.rms import DEFAULT_BAND_EDGES, RMSDetector
from damperwatch.simulators import CORNERS, POINTS, lead_in_time
from damperwatch.simulators.simulate import kmh_to_ms

SPEEDS = tuple(range(60, 161, 10))
LEVELS = (0.0, 0.2, 0.4, 0.6, 0.8)
TRACK_LENGTH = 2000.0
TRUE_SIGMA, TRUE_CROSS = 2.5, 0.8  # mm, against references at 1 mm


def separations(points: tuple[str, str], band_edges) -> np.ndarray:
    """d per (speed, damper, level), shape (len(SPEEDS), 4, len(LEVELS))."""
    det = RMSDetector(points=points, band_edges=band_edges).fit()
    labels, corners, levels = (det.hypothesis_labels_, det.hypothesis_corners_,
                               det.hypothesis_levels_)
    out = np.empty((len(SPEEDS), len(CORNERS), len(LEVELS)))
    for i, v in enumerate(SPEEDS):
        ref = det.references(float(v))
        duration = TRACK_LENGTH / kmh_to_ms(v) - lead_in_time(v)
        for j, c in enumerate(CORNERS):
            for k, lv in enumerate(LEVELS):
                h = int(np.flatnonzero((corners == c) & np.isclose(levels, lv))[0])
                ms = TRUE_SIGMA**2 * ref.vertical[h] + TRUE_CROSS**2 * ref.cross[h]
                _, chi2 = det._fit_hypotheses(ms, duration, float(v))
                out[i, j, k] = np.sqrt(max(chi2[labels != c].min(), 0.0))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="analysis/output")
    args = ap.parse_args(argv)
    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    pairs = list(itertools.combinations(POINTS, 2))
    result = {"speeds_kmh": SPEEDS, "levels": LEVELS, "dampers": CORNERS,
              "true_sigma_mm": TRUE_SIGMA, "true_cross_level_mm": TRUE_CROSS, "variants": {}}
    for variant, edges in (("bands", DEFAULT_BAND_EDGES), ("broadband", (3.0, 120.0))):
        rows = {}
        for pair in pairs:
            d = separations(pair, edges)
            err = scipy.stats.norm.cdf(-d / 2)
            rows["-".join(pair)] = {
                "score": float(err.mean()),
                "min_d_per_level": d.min(axis=(0, 1)).round(2).tolist(),
                "median_d_per_level": np.median(d, axis=(0, 1)).round(2).tolist(),
                "error_per_damper": err.mean(axis=(0, 2)).round(3).tolist(),
                "d": d.round(3).tolist(),
            }
        best = min(rows, key=lambda k: rows[k]["score"])
        result["variants"][variant] = {"pairs": rows, "best": best}
        print(f"\n{variant}: band edges {edges} m; best pair {best}")
        print(f"{'pair':10s} {'score':>7s}  median d at levels {LEVELS}   error per damper")
        for name, r in sorted(rows.items(), key=lambda kv: kv[1]["score"]):
            print(f"{name:10s} {r['score']:7.3f}  {r['median_d_per_level']}  "
                  f"{r['error_per_damper']}")
    (out_dir / "choose_points.json").write_text(json.dumps(result, indent=1))
    _plot(result, out_dir / "choose_points.png")
    return 0


def _plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, (variant, data) in zip(axes, result["variants"].items()):
        names = sorted(data["pairs"], key=lambda k: data["pairs"][k]["score"])
        for name in names[:4]:
            d = np.asarray(data["pairs"][name]["d"])
            ax.plot(result["speeds_kmh"], d[:, :, 2].min(axis=1), marker="o",
                    label=f"{name} (score {data['pairs'][name]['score']:.3f})")
        ax.set_title(f"{variant}: worst damper at 0.4 c_b")
        ax.set_xlabel("speed [km/h]")
        ax.axhline(4, color="grey", lw=0.8, ls="--")
        ax.legend(fontsize=8)
    axes[0].set_ylabel("separation d (noise units)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
