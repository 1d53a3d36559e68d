"""Time to score one 2 km record at 140 km/h (500 Hz) with the RMS and Kalman detectors.

The Kalman bank (all hypotheses and the nuisance-sensitivity filters, then the
profile) on its fast steady-state path is timed side by side with the
baseline a researcher would otherwise write: filterpy's ``KalmanFilter``
predict/update loop over the same record, once per model of the bank, on the
same models and the same samples (the detector subsamples to ``max_fs`` =
100 Hz; the model is discretised at that rate, so both paths compute the same
innovations).  Also printed: filterpy at the record's full 500 Hz on one
hypothesis, scaled to the bank, and the log-likelihood agreement of the
detector's two methods (``method="steady-state"`` and ``"filterpy"``).

Usage::

    python benchmarks/bench_kalman.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from threadpoolctl import threadpool_limits

from damperwatch.detectors.filterpy_adapter import run_filterpy
from damperwatch.detectors.kalman import KalmanDetector, filter_model, steady_state_filter
from damperwatch.detectors.rms import RMSDetector, reference_table
from damperwatch.simulators import BogieParameters, DamperState, TrackSettings, simulate


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    track = TrackSettings(length=2000.0, synthesis="gaussian", cross_level_sigma=0.7e-3)
    rec = simulate(140.0, DamperState({"21": 0.4}), track=track, seed=1, fs=500.0)
    print(f"record: {rec.n_samples} samples x {len(rec.channels)} points at {rec.fs:g} Hz "
          f"({rec.duration:.1f} s), damper 21 at 0.4 c_b")

    # RMS detector -----------------------------------------------------------------------
    rms = RMSDetector().fit()
    reference_table.cache_clear()
    t0 = time.perf_counter()
    label = rms.predict([rec])[0]
    cold = time.perf_counter() - t0
    warm = _best(lambda: rms.predict([rec]), args.repeat)
    print(f"\nRMS detector ({'-'.join(rms.points_)}, {rms.hypothesis_labels_.size} hypotheses): "
          f"{cold * 1e3:.0f} ms cold (reference tables at two speed nodes), "
          f"{warm * 1e3:.1f} ms warm -> {label}")

    # Kalman bank --------------------------------------------------------------------------
    kal = KalmanDetector().fit()
    n_hyp = len(kal.filter_models(rec.speed_kmh, rec.fs / 5))
    filter_model.cache_clear()
    steady_state_filter.cache_clear()
    def score():
        kal.__dict__.pop("_memo", None)  # the scoring memo would make repeats free
        return kal.detect([rec])[0]

    t0 = time.perf_counter()
    detection = score()
    cold = time.perf_counter() - t0
    warm = _best(score, args.repeat)
    ll_fast = kal.log_likelihood([rec])[0]
    label = f"{detection.damper} at {detection.remaining_fraction:.2f}"
    print(f"\nKalman bank ({'-'.join(kal.points_)}, {kal.hypothesis_labels_.size} hypotheses "
          f"+ {n_hyp - kal.hypothesis_labels_.size} sensitivity filters, steady-state path): "
          f"{cold * 1e3:.0f} ms cold (discretise + Riccati for every model), "
          f"{warm * 1e3:.1f} ms warm (filters, profile, severity) -> {label}")

    step = math.floor(rec.fs / kal.max_fs + 1e-9)
    y = rec.select(kal.points_).accelerations[:, ::step]
    models = kal.filter_models(rec.speed_kmh, rec.fs / step)
    # Started at the steady-state covariance, as the detector's filterpy method is (the
    # loop costs the same from any start).
    starts = [f.P - f.K @ f.S @ f.K.T for f in map(steady_state_filter, models)]
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        runs = [run_filterpy(m.F, m.H, m.Q, m.R, y.T, P0=p0) for m, p0 in zip(models, starts)]
        t_fp = time.perf_counter() - t0
        # filterpy at the record's own rate, one hypothesis, scaled to the bank.
        m500 = filter_model(BogieParameters(), DamperState(), 140.0, rec.fs, kal.points_,
                            kal.sigma, kal.cross_level_sigma, kal.measurement_noise,
                            kal.pade_order, kal.wavelength_min, kal.lowpass_order)
        y500 = rec.select(kal.points_).accelerations
        t0 = time.perf_counter()
        run_filterpy(m500.F, m500.H, m500.Q, m500.R, y500.T)
        t_fp500 = (time.perf_counter() - t0) * n_hyp
    ll_fp = KalmanDetector(method="filterpy").fit().log_likelihood([rec])[0]
    start = math.ceil(rec.analysis_start * rec.fs / step - 1e-9)
    print(f"filterpy predict/update loop, same {y.shape[1]} samples, {n_hyp} models: "
          f"{t_fp:.2f} s  ->  steady-state path is {t_fp / warm:.0f}x faster warm, "
          f"{t_fp / cold:.0f}x cold")
    print(f"filterpy at the full {rec.fs:g} Hz ({y500.shape[1]} samples), scaled to the bank: "
          f"{t_fp500:.1f} s  ->  {t_fp500 / warm:.0f}x warm")
    rel = np.abs(ll_fast - ll_fp) / np.abs(ll_fp)
    print(f"profiled log-likelihood (after the lead-in) fast vs filterpy: max relative difference "
          f"{rel.max():.1e}; max |difference| {np.abs(ll_fast - ll_fp).max():.2f} against a "
          f"spread of {np.ptp(ll_fast):.0f} between hypotheses; same best hypothesis: "
          f"{np.argmax(ll_fast) == np.argmax(ll_fp)}")
    per_step = max(np.abs(r.innovations[start:] - r2).max() for r, r2 in zip(
        runs, [steady_state_filter(m).innovations(y).T[start:] for m in models]))
    print(f"innovations after the lead-in: max |fast - filterpy| = {per_step:.2e} m/s^2 "
          f"(record RMS {np.sqrt(np.mean(y**2)):.2f} m/s^2)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
