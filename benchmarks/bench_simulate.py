"""Benchmark: damperwatch.simulate against solve_ivp, lsim and cont2discrete + dlsim.

One record (default 2 km at 140 km/h, 500 Hz output) of the 22-state model is
computed four ways, in one run:

* ``damperwatch.simulators.simulate`` (exact cubic-hold modal recurrence);
* ``solve_ivp(method="LSODA")`` as typed (finite-difference Jacobian), LSODA with the
  exact Jacobian ``A``, and ``solve_ivp(method="RK45")``, all with rtol 1e-6,
  on the same ``A, B, C, D`` and the same track realisation, the irregularity
  under each wheel evaluated at arbitrary t by direct summation of the
  profile's 300 cosines (eq. 43), with the smoothing of eq. (44) and the rear
  wheelset's delay ``2 a_b`` -- the way a researcher would write the right-hand
  side for a general-purpose solver.

Each is compared with the closed-form steady state (``steady_state``) and with
the others after the lead-in.  Then the throughput of many records (different
seeds; and a different damper state every record) and the peak memory.

What a controls researcher would write for a linear model, at equal accuracy
(``--controls``, on by default): ``scipy.signal.lsim`` (first-order hold) and
``scipy.signal.cont2discrete`` + ``dlsim`` (zero- and first-order hold) on the
same ``A, B, C, D`` and the same irregularity under each wheel (exact values
from the profile), the input grid refined by 1, 2, 4, ... until the error
against the closed form after the lead-in is no larger than damperwatch's.
"Equal" is within 20 %; damperwatch's error there (~1e-7) is mostly the
transient left at the end of the lead-in, which every exact method shares.  The
time ratio is measured where that accuracy is reached within the time budget,
otherwise extrapolated from the last two refinements (error ~ dt^k with the
measured k; flagged "extrap.").

Usage::

    python benchmarks/bench_simulate.py            # full run (several minutes: RK45 is slow)
    python benchmarks/bench_simulate.py --quick    # 500 m record, 50 records
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import time
import tracemalloc

import numpy as np
import scipy.integrate
import scipy.signal

from damperwatch.simulators import (
    CORNERS,
    POINTS,
    BogieParameters,
    DamperState,
    TrackSettings,
    simulate,
    state_space,
    steady_state,
    synthesise,
)


def smoothing(x: float, length: float) -> float:
    """Eq. (44): 6 s^5 - 15 s^4 + 10 s^3 with s = x / L0 on 0 < x < L0, 0 before, 1 after."""
    if x <= 0.0:
        return 0.0
    if x >= length:
        return 1.0
    s = x / length
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


class DirectTrackInput:
    """Irregularity under wheels 11, 12, 21, 22 at any time t, by direct summation of eq. (43)."""

    def __init__(self, profile, speed: float, wheelbase: float) -> None:
        rails = profile.rails  # (2, P) complex amplitudes of rail 1 and rail 2 [m]
        self.amplitude = np.abs(rails)
        self.phase = np.angle(rails)
        self.wavenumber = profile.wavenumbers
        self.speed = speed
        self.wheelbase = wheelbase
        self.length = profile.settings.smoothing_length

    def __call__(self, t: float) -> np.ndarray:
        x1 = self.speed * t  # leading wheelset [m]
        x2 = x1 - self.wheelbase  # trailing wheelset, 2 a_b behind
        arg = np.multiply.outer((x1, x2), self.wavenumber)[:, None, :] + self.phase  # (j, k, P)
        eta = (self.amplitude * np.cos(arg)).sum(axis=-1)  # (j, k)
        eta[0] *= smoothing(x1, self.length)
        eta[1] *= smoothing(x2, self.length)
        return eta.ravel()  # wheels 11, 12, 21, 22


def solve_reference(method: str, rtol: float, model, track_input, t_eval: np.ndarray,
                    exact_jacobian: bool = False) -> tuple[np.ndarray, dict]:
    """Accelerations (5, n) from solve_ivp on xdot = A x + B u(t), sampled at t_eval.

    ``exact_jacobian`` hands LSODA the constant Jacobian ``A`` instead of letting it
    difference the right-hand side 22 times per Jacobian update.
    """
    A, B = model.A, model.B
    n_dof = A.shape[0] // 2
    # States: displacements ~1e-3 m (rails ~1e-4 m), velocities ~1e-2 m/s.  atol = rtol x
    # 1e-4 m and 1e-2 m/s keeps the absolute test 10-100x below the relative one.
    atol = rtol * np.concatenate([np.full(n_dof, 1e-4), np.full(n_dof, 1e-2)])
    sol = scipy.integrate.solve_ivp(
        lambda t, x: A @ x + B @ track_input(t), (t_eval[0], t_eval[-1]), np.zeros(2 * n_dof),
        method=method, t_eval=t_eval, rtol=rtol, atol=atol,
        **({"jac": lambda t, x: A} if exact_jacobian else {}))
    if not sol.success:
        raise RuntimeError(f"{method} failed: {sol.message}")
    u = np.column_stack([track_input(t) for t in t_eval])
    return model.C @ sol.y + model.D @ u, {"nfev": sol.nfev}


def relative_rms_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per channel: RMS(a - b) / RMS(b)."""
    return np.sqrt(np.mean((a - b) ** 2, axis=1) / np.mean(b**2, axis=1))


def rms_value_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per channel: |RMS(a) / RMS(b) - 1| (what an RMS-based detector sees)."""
    return np.abs(np.sqrt(np.mean(a**2, axis=1) / np.mean(b**2, axis=1)) - 1.0)


def timed(fn, *args, **kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start


def _worst(acc: np.ndarray, start: int, closed: np.ndarray) -> float:
    return float(relative_rms_difference(acc[:, start:], closed).max())


def _lsim(model, u_fine: np.ndarray, t_fine: np.ndarray) -> np.ndarray:
    _, y, _ = scipy.signal.lsim((model.A, model.B, model.C, model.D), u_fine.T, t_fine)
    return y.T


def _dlsim(model, u_fine: np.ndarray, dt: float, method: str) -> np.ndarray:
    system = scipy.signal.cont2discrete((model.A, model.B, model.C, model.D), dt, method=method)
    _, y, _ = scipy.signal.dlsim(system, u_fine.T)
    return y.T


def controls_comparison(record, profile, model, params, speed_kmh: float, start: int,
                        closed: np.ndarray, budget: float = 25.0) -> list[dict]:
    """lsim and cont2discrete + dlsim refined to damperwatch's accuracy (see the docstring)."""
    v, fs, n = speed_kmh / 3.6, record.fs, record.n_samples
    dw_times = [timed(simulate, speed_kmh, DamperState(record.metadata["damping_fractions"],
                                                       record.metadata["stiffness_fractions"],
                                                       allow_above_one=True),
                      params, profile, fs=fs)[1] for _ in range(5)]
    t_dw = float(np.median(dw_times))
    target = _worst(record.accelerations, start, closed)
    print(f"\nequal accuracy against the closed form after the lead-in: damperwatch "
          f"{target:.1e} in {t_dw * 1e3:.1f} ms (median of 5)")
    print(f"{'method':<26}{'refine':>7}{'steps':>9}{'error':>10}{'time s':>9}{'x dw':>9}")
    runs = [("lsim (FOH)", lambda u, t, dt: _lsim(model, u, t)),
            ("c2d zoh + dlsim", lambda u, t, dt: _dlsim(model, u, dt, "zoh")),
            ("c2d foh + dlsim", lambda u, t, dt: _dlsim(model, u, dt, "foh"))]
    rows = []
    for name, run in runs:
        history, spent, refine = [], 0.0, 1
        while True:
            t_fine = np.arange((n - 1) * refine + 1) / (fs * refine)
            u_fine, _ = profile.wheel_inputs(t_fine, v, 2 * params.a_b)
            y, elapsed = timed(run, u_fine, t_fine, 1 / (fs * refine))
            spent += elapsed
            err = _worst(y[:, ::refine], start, closed)
            history.append((refine, err, elapsed))
            if err <= 1.2 * target or spent + 2.2 * elapsed > budget:
                break
            refine *= 2
        refine, err, elapsed = history[-1]
        note = ""
        if err > 1.2 * target and len(history) >= 2 and history[-2][1] > err:
            order = math.log2(history[-2][1] / err)
            factor = (err / target) ** (1 / order)
            elapsed, note = elapsed * factor, f" extrap. (error ~ dt^{order:.1f})"
        elif err > 1.2 * target:
            note = " (accuracy not reached)"
        rows.append({"method": name, "refine": refine, "error": err, "seconds": elapsed,
                     "ratio": elapsed / t_dw})
        print(f"{name:<26}{refine:>7}{(n - 1) * refine + 1:>9}{err:>10.1e}{elapsed:>9.2f}"
              f"{elapsed / t_dw:>9.0f}{note}")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="500 m record and 50 records for the throughput")
    parser.add_argument("--speed", type=float, default=140.0, help="km/h (default 140)")
    parser.add_argument("--length", type=float, default=None, help="track length [m]")
    parser.add_argument("--fs", type=float, default=500.0, help="output rate [Hz]")
    parser.add_argument("--records", type=int, default=None, help="records for the throughput")
    parser.add_argument("--damper", default="11=0.4",
                        help="damper state of the comparison, JK=FRACTION[,JK=FRACTION]")
    parser.add_argument("--skip-rk45", action="store_true", help="leave out RK45 (slowest)")
    parser.add_argument("--loose", action="store_true",
                        help="also run LSODA at rtol 1e-4 (exact Jacobian)")
    parser.add_argument("--no-controls", dest="controls", action="store_false",
                        help="leave out lsim / cont2discrete + dlsim at equal accuracy")
    parser.add_argument("--only-controls", action="store_true",
                        help="run only the lsim / dlsim comparison (and damperwatch)")
    args = parser.parse_args(argv)
    length = args.length or (500.0 if args.quick else 2000.0)
    n_records = args.records or (50 if args.quick else 1000)

    damper = DamperState({k: float(v) for k, v in
                          (item.split("=") for item in args.damper.split(",") if item)})
    params = BogieParameters()
    track = TrackSettings(length=length, cross_level_sigma=0.5e-3)
    profile = synthesise(track, seed=0)
    speed = args.speed / 3.6

    print(f"record: {length:g} m at {args.speed:g} km/h, fs {args.fs:g} Hz, damper "
          f"{damper.damping_dict()}, track sigma {track.sigma * 1e3:.1f} mm + cross-level "
          f"{track.cross_level_sigma * 1e3:.1f} mm, seed 0")

    # --- damperwatch (first call builds and discretises the model; later calls reuse it) ---
    record, t_first = timed(simulate, args.speed, damper, params, profile, fs=args.fs)
    repeats = [timed(simulate, args.speed, damper, params, profile, fs=args.fs)[1]
               for _ in range(5)]
    t_dw = float(np.median(repeats))
    t_eval = record.time
    start = math.ceil(record.analysis_start * record.fs)
    closed = steady_state(t_eval, profile, args.speed, damper, params)[:, start:]
    results = {"damperwatch": (record.accelerations, t_dw, "-")}

    # --- general-purpose solvers on the same model and the same track ---
    model = state_space(params, damper)
    track_input = DirectTrackInput(profile, speed, 2 * params.a_b)
    # rtol 1e-6 as the issue asks.  LSODA as typed (finite-difference Jacobian) and with the
    # exact Jacobian A (what a careful researcher passes for a linear model); --loose adds
    # LSODA at rtol 1e-4 to see whether a looser tolerance buys speed.
    methods = [("LSODA", "LSODA", 1e-6, False), ("LSODA jac=A", "LSODA", 1e-6, True)]
    if not args.skip_rk45:
        methods.append(("RK45", "RK45", 1e-6, False))
    if args.loose:
        methods.append(("LSODA 1e-4", "LSODA", 1e-4, True))
    if args.controls:
        controls_comparison(record, profile, model, params, args.speed, start, closed)
    if args.only_controls:
        return 0
    for label, method, rtol, exact_jacobian in methods:
        (acc, info), elapsed = timed(solve_reference, method, rtol, model, track_input, t_eval,
                                     exact_jacobian)
        results[label] = (acc, elapsed, str(info["nfev"]))

    print(f"\nlead-in excluded: t >= {record.analysis_start:.2f} s "
          f"({record.analysis_start * speed:.0f} m); damperwatch first call "
          f"{t_first * 1e3:.1f} ms (model build + discretisation), then median of 5\n")
    header = (f"{'method':<13} {'wall [s]':>10} {'x damperwatch':>14} {'RHS evals':>10} "
              f"{'vs closed form':>15} {'RMS vs closed':>14} {'vs damperwatch':>15}")
    print(header)
    print("-" * len(header))
    dw = results["damperwatch"][0][:, start:]
    for name, (acc, elapsed, nfev) in results.items():
        a = acc[:, start:]
        vs_closed = relative_rms_difference(a, closed).max()
        rms_closed = rms_value_difference(a, closed).max()
        vs_dw = "-" if name == "damperwatch" else f"{relative_rms_difference(a, dw).max():.2e}"
        print(f"{name:<13} {elapsed:>10.4f} {elapsed / t_dw:>14.0f} {nfev:>10} "
              f"{vs_closed:>15.2e} {rms_closed:>14.2e} {vs_dw:>15}")
    print("(differences: max over the 5 points of RMS(a - b) / RMS(b); 'RMS vs closed' is "
          "|RMS(a)/RMS(b) - 1|)")

    print("\nper point, relative RMS difference (lead-in excluded):")
    print(f"{'pair':<28}" + "".join(f"{p:>10}" for p in POINTS))
    for name in results:
        if name != "damperwatch":
            d = relative_rms_difference(results[name][0][:, start:], dw)
            print(f"{name + ' vs damperwatch':<28}" + "".join(f"{v:>10.2e}" for v in d))
    for name in results:
        d = relative_rms_difference(results[name][0][:, start:], closed)
        print(f"{name + ' vs closed form':<28}" + "".join(f"{v:>10.2e}" for v in d))

    # --- throughput ---
    settings = TrackSettings(length=length)
    t0 = time.perf_counter()
    for seed in range(n_records):
        simulate(args.speed, damper, params, settings, seed=seed, fs=args.fs)
    same = n_records / (time.perf_counter() - t0)
    # One corner degraded anywhere in [0, 1], the others healthy within +/-10 %, springs +/-5 %.
    rng = np.random.default_rng(2024)
    states = []
    for _ in range(n_records):
        damping = dict(zip(CORNERS, rng.uniform(0.9, 1.1, 4)))
        damping[CORNERS[rng.integers(4)]] = rng.uniform(0.0, 1.0)
        states.append(DamperState(damping, dict(zip(CORNERS, rng.uniform(0.95, 1.05, 4))),
                                  allow_above_one=True))
    t0 = time.perf_counter()
    for seed, state in enumerate(states):
        simulate(args.speed, state, params, settings, seed=seed, fs=args.fs)
    varied = n_records / (time.perf_counter() - t0)
    print(f"\nthroughput, {n_records} records of {length:g} m, one process:")
    print(f"  same damper state, different seeds:       {same:8.1f} records/s")
    print(f"  different damper state every record:      {varied:8.1f} records/s "
          "(one corner in [0, 1], others 0.9-1.1, springs 0.95-1.05)")

    # --- memory ---
    tracemalloc.start()
    simulate(args.speed, DamperState({"22": 0.3}), params, settings, seed=1, fs=args.fs)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    n_samples = record.n_samples
    print(f"\npeak traced memory of one simulate() call: {peak / 2**20:.1f} MiB "
          f"(the record itself: {5 * n_samples * 8 / 2**20:.2f} MiB)")
    print(f"peak resident set size of this process:    "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
    print(f"\nmachine: {os.cpu_count()} CPUs, load average at the end "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())} (wall times scale with contention; "
          "the ratios come from one run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
