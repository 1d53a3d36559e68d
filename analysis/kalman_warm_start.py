"""Would a warm-started Riccati solver pay?  Newton-Kleinman from a neighbour's solution.

Round kspeed2 (issue 8's benchmark): the track profile solves the Riccati
equation of neighbouring models one after another (the delay candidates 1/60
of the model's delay apart, the sensor noises a factor 0.7 apart, the
cross-level intensities), so each could start Newton-Kleinman (one Stein
equation per step, :func:`~damperwatch.detectors.lyapunov.stein`) from its
neighbour's solution instead of the structured doubling.  This prints, for
the healthy model and damper 12 at 0 of the bank at 140 km/h and 100 Hz, the
relative distance ``|X_k - P| / |P|`` of the first six Kleinman iterates from
the solver's solution ``P`` (:func:`~damperwatch.detectors.riccati.solve_riccati`),
started at the neighbour's, and the time of one whole solve against that of
one Stein equation (median of 10, same process).

Usage: ``python analysis/kalman_warm_start.py`` (a few seconds).
"""

from __future__ import annotations

import time

import numpy as np
from threadpoolctl import threadpool_limits

from damperwatch.detectors.kalman import KalmanDetector, filter_model
from damperwatch.detectors.lyapunov import stein
from damperwatch.detectors.riccati import solve_riccati

#: (track of the neighbour solved first, track of the model to solve): delay factor,
#: cross-level sigma [m], sensor noise [m/s^2]; neighbours as the track profile has them.
PAIRS = (((1.0, 0.7e-3, 0.02), (1.0 + 0.05 / 3, 0.7e-3, 0.02)),  # next delay candidate
         ((1.0, 0.7e-3, 0.02), (1.0, 0.7e-3, 0.014)),  # next sensor noise
         ((1.0, 0.7e-3, 0.02), (1.0, 0.28e-3, 0.02)))  # next cross-level
#: Bank indices: the healthy model, damper 12 at 0.
MODELS = (0, 12)


def _median_ms(fn, repeats: int = 10) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times))


def main() -> int:
    det = KalmanDetector().fit()
    with threadpool_limits(limits=1, user_api="blas"):
        for near, far in PAIRS:
            for index in MODELS:
                m0 = filter_model.__wrapped__(*det._bank_keys(140.0, 100.0, near)[index])
                m1 = filter_model.__wrapped__(*det._bank_keys(140.0, 100.0, far)[index])
                P0 = solve_riccati(m0.F, m0.H, m0.Q, m0.R)
                P1 = solve_riccati(m1.F, m1.H, m1.Q, m1.R)
                X, errors = P0, []
                for _ in range(6):
                    L = m1.F @ X @ m1.H.T @ np.linalg.inv(m1.H @ X @ m1.H.T + m1.R)
                    X = stein(m1.F - L @ m1.H, L @ m1.R @ L.T + m1.Q)
                    X = 0.5 * (X + X.T)
                    errors.append(np.abs(X - P1).max() / np.abs(P1).max())
                print(f"{near} -> {far}, model {index}: start "
                      f"{np.abs(P0 - P1).max() / np.abs(P1).max():.1e}, after each step "
                      + " ".join(f"{e:.1e}" for e in errors))
        F, H, Q, R = m1.F, m1.H, m1.Q, m1.R
        L = F @ P1 @ H.T @ np.linalg.inv(H @ P1 @ H.T + R)
        print(f"one whole Riccati solve {_median_ms(lambda: solve_riccati(F, H, Q, R)):.2f} ms, "
              f"one Stein equation {_median_ms(lambda: stein(F - L @ H, L @ R @ L.T + Q)):.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
