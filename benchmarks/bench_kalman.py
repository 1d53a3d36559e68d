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

First, side by side in one run (CPU time of this process, so that the other
jobs of a shared machine weigh less): building one new model of the bank
(``filter_model`` and ``steady_state_filter`` into the compact modal filter,
at a new track, as a warm record does) the reference way, as at commit fed57b4
(``_reference_build``: the bogie's state space and the track model rebuilt
for every model, the eigenvectors' condition number by an SVD), against the
current one; and the modal pass of the bank's 31 filters, the reference
(``_reference_modal_innovations``: the blocked pass of fed57b4) against
:func:`~damperwatch.detectors.kalman.modal_innovations`; each with the
largest difference of their results.  ``--build-only`` stops there.

Usage::

    python benchmarks/bench_kalman.py [--repeat 3] [--build-only]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from damperwatch.detectors import kalman
from damperwatch.detectors.discretise import discretise
from damperwatch.detectors.filterpy_adapter import run_filterpy
from damperwatch.detectors.kalman import (
    KalmanDetector,
    filter_model,
    modal_innovations,
    steady_state_filter,
)
from damperwatch.detectors.riccati import solve_riccati
from damperwatch.detectors.rms import RMSDetector, reference_table
from damperwatch.detectors.shaping import track_input_model
from damperwatch.simulators import (
    POINTS,
    BogieParameters,
    DamperState,
    TrackSettings,
    simulate,
    state_space,
)
from damperwatch.simulators.simulate import kmh_to_ms


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _reference_build(params, damper, speed_kmh, fs, points, sigma, cross_level_sigma,
                     measurement_noise, pade_order, wavelength_min, lowpass_order,
                     delay_factor):
    """One model's modal filter as fed57b4 built it: (mu, forcing, output, S)."""
    ss = state_space(params, damper)
    track = track_input_model(kmh_to_ms(speed_kmh), sigma, cross_level_sigma,
                              2 * params.a_b * delay_factor, pade_order, wavelength_min,
                              lowpass_order)
    nb, nt = ss.A.shape[0], track.A.shape[0]
    A = np.block([[ss.A, ss.B @ track.E], [np.zeros((nt, nb)), track.A]])
    G = np.vstack([np.zeros((nb, 2)), track.G])
    rows = [POINTS.index(p) for p in points]
    H = np.hstack([ss.C[rows], ss.D[rows] @ track.E])
    W = G @ track.Qc @ G.T
    P = scipy.linalg.solve_continuous_lyapunov(A, -W)
    P = 0.5 * (P + P.T)
    scale = np.sqrt(np.clip(np.diag(P), 0.0, None))
    scale[scale < 1e-12 * scale.max()] = 1.0
    Ti = 1.0 / scale
    F, Q = discretise(Ti[:, None] * A * scale[None, :], Ti[:, None] * W * Ti[None, :], 1.0 / fs)
    H = H * scale[None, :]
    R = measurement_noise**2 * np.eye(len(points))
    P = solve_riccati(F, H, Q, R)
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T
    lam, V = np.linalg.eig(F @ (np.eye(F.shape[0]) - K @ H))
    if np.linalg.cond(V) > 1e10:
        raise RuntimeError("closed loop not diagonalisable")
    keep = lam.imag >= 0
    weight = np.where(lam.imag > 0, 2.0, 1.0)[keep]
    forcing = np.linalg.solve(V, F @ K)[keep]
    return lam[keep], forcing, (H @ V)[:, keep] * weight, S


def _reference_modal_innovations(filters, y, L=64, per_pass=128):
    """The blocked modal pass of fed57b4: zero-start blocks, then the carry added."""
    m, n = y.shape
    nb = max(1, -(-n // L))
    late = np.zeros((nb * L, m))
    late[1:n] = y[:, :n - 1].T
    late = late.reshape(nb, L, m).transpose(1, 0, 2).reshape(L * nb, m)
    out, start = [], 0
    while start < len(filters):
        stop, modes = start, 0
        while stop < len(filters) and (stop == start or
                                       modes + filters[stop].mu.size <= per_pass):
            modes += filters[stop].mu.size
            stop += 1
        group = filters[start:stop]
        mu = np.concatenate([f.mu for f in group])
        z = (late @ np.concatenate([f.forcing for f in group]).T).reshape(L, nb, modes)
        buf = np.empty((nb, modes), dtype=complex)
        for j in range(1, L):
            np.multiply(z[j - 1], mu, out=buf)
            z[j] += buf
        power = np.cumprod(np.broadcast_to(mu, (L, modes)), axis=0)
        carry = np.zeros((nb, modes), dtype=complex)
        for b in range(1, nb):
            np.multiply(carry[b - 1], power[-1], out=carry[b])
            carry[b] += z[-1, b - 1]
        for j in range(L):
            np.multiply(carry, power[j], out=buf)
            z[j] += buf
        Wo = np.zeros((2 * modes, m * len(group)))
        col = 0
        for i, f in enumerate(group):
            k = f.mu.size
            Wo[2 * col:2 * (col + k):2, m * i:m * (i + 1)] = f.output.real.T
            Wo[2 * col + 1:2 * (col + k):2, m * i:m * (i + 1)] = -f.output.imag.T
            col += k
        hx = (z.reshape(L * nb, modes).view(float) @ Wo).reshape(L, nb, len(group), m)
        out += list(y - hx.transpose(2, 3, 1, 0).reshape(len(group), m, nb * L)[:, :, :n])
        start = stop
    return out


def _cpu(fn) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def build_and_run_figures(rec, rounds: int = 3) -> dict:
    """Model build and modal pass, reference against current, in one run (CPU times)."""
    det = KalmanDetector().fit()
    fs = rec.fs / 5
    y = rec.select(det.points_).accelerations[:, ::5]
    ref_t, new_t, diff = [], [], 0.0
    with threadpool_limits(limits=1, user_api="blas"):
        kalman._modal_filter.__wrapped__(*det._bank_keys(rec.speed_kmh, fs)[0])  # imports
        for r in range(rounds):
            # A new track each round and each path (no cached noise-free model helps).
            ref_keys = det._bank_keys(rec.speed_kmh, fs, (1.0 + 0.004 * r, 0.7e-3, 0.02))
            new_keys = det._bank_keys(rec.speed_kmh, fs, (1.002 + 0.004 * r, 0.7e-3, 0.02))
            ref_t.append(_cpu(lambda k=ref_keys: [_reference_build(*key) for key in k]))
            new_t.append(_cpu(lambda k=new_keys: [kalman._modal_filter.__wrapped__(*key)
                                                  for key in k]))
        for key in det._bank_keys(rec.speed_kmh, fs, (0.99, 0.35e-3, 0.014)):
            ref = _reference_build(*key)
            new = kalman._modal_filter.__wrapped__(*key)
            for a, b in zip(ref, (new.mu, new.forcing, new.output, new.S)):
                diff = max(diff, float(np.abs(a - b).max() / np.abs(a).max()))
        n_models = len(ref_keys)
        filters = [kalman._modal_filter(*key) for key in ref_keys]
        run_ref = min(_cpu(lambda: _reference_modal_innovations(filters, y))
                      for _ in range(rounds))
        run_new = min(_cpu(lambda: modal_innovations(filters, y)) for _ in range(rounds))
        nu_diff = max(float(np.abs(a - b).max()) for a, b in
                      zip(_reference_modal_innovations(filters, y), modal_innovations(filters, y)))
    b_ref, b_new = min(ref_t) / n_models, min(new_t) / n_models
    print(f"model build, one new model of the bank (best of {rounds} banks of {n_models}, CPU):"
          f"\n  reference (fed57b4) {b_ref * 1e3:6.2f} ms   current {b_new * 1e3:6.2f} ms   "
          f"ratio {b_ref / b_new:.2f}x   max relative difference of mu, forcing, output, S "
          f"{diff:.1e}")
    print(f"modal pass, {n_models} filters x {y.shape[1]} samples (best of {rounds}, CPU):\n"
          f"  reference (fed57b4) {run_ref * 1e3:6.1f} ms   current {run_new * 1e3:6.1f} ms   "
          f"ratio {run_ref / run_new:.2f}x   max |difference| of the innovations "
          f"{nu_diff:.1e} m/s^2 (|y| up to {np.abs(y).max():.2f})")
    return {"build_ms": [b_ref * 1e3, b_new * 1e3], "build_max_rel_diff": diff,
            "run_ms": [run_ref * 1e3, run_new * 1e3], "run_max_abs_diff": nu_diff}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--build-only", action="store_true",
                    help="only the model build and modal pass, reference against current")
    args = ap.parse_args(argv)
    track = TrackSettings(length=2000.0, synthesis="gaussian", cross_level_sigma=0.7e-3)
    rec = simulate(140.0, DamperState({"21": 0.4}), track=track, seed=1, fs=500.0)
    print(f"record: {rec.n_samples} samples x {len(rec.channels)} points at {rec.fs:g} Hz "
          f"({rec.duration:.1f} s), damper 21 at 0.4 c_b")
    build_and_run_figures(rec, args.repeat)
    if args.build_only:
        return 0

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
