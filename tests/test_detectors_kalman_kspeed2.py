"""Round kspeed2: the Kalman bank's cheaper paths give the very results of the old ones.

The Lyapunov and Stein solvers of :mod:`damperwatch.detectors.lyapunov` are
scipy's algorithm without its per-call overhead: each is checked equal to
scipy bit for bit, and (independently of scipy) to solve its equation.  The
chunked modal pass (``modal_innovations`` a few rows of blocks at a time) is
checked equal bit for bit to the same pass in one chunk, and to the sequential
recursion run mode by mode with ``scipy.signal.lfilter``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from damperwatch.detectors import kalman
from damperwatch.detectors.kalman import (
    KalmanDetector,
    filter_model,
    modal_innovations,
    steady_state_filter,
)
from damperwatch.detectors.lyapunov import continuous_lyapunov, stein
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import BogieParameters, DamperState, state_space


def _bank_model(index: int, track=(0.97, 0.07e-3, 0.007), speed=73.0):
    """A model of the bank: by default of the worst-conditioned one of the rounding check
    (73 km/h, both rails nearly alike, low sensor noise)."""
    det = KalmanDetector().fit()
    return filter_model.__wrapped__(*det._bank_keys(speed, 100.0, track)[index])


def _newton_step(m):
    """The closed loop and right-hand side of the Riccati solver's Newton step at the
    solution (what riccati.solve_riccati hands to stein)."""
    P = scipy.linalg.solve_discrete_are(m.F.T, m.H.T, m.Q, m.R)
    L = m.F @ P @ m.H.T @ np.linalg.inv(m.H @ P @ m.H.T + m.R)
    return m.F - L @ m.H, L @ m.R @ L.T + m.Q


@pytest.mark.parametrize("index", [0, 1, 24])  # healthy, damper 11 at 0, a stiffness step
def test_stein_is_scipy_bit_for_bit_and_solves_its_equation(index):
    a, q = _newton_step(_bank_model(index))
    X = stein(a, q)
    assert np.array_equal(X, scipy.linalg.solve_discrete_lyapunov(a, q))
    # Independently of scipy, that it solves the equation: a wrong transpose or sign
    # leaves a residual of the order of |X|; the bilinear transform's rounding, about
    # 1e-7 of |X| on these ill-conditioned closed loops (slowest mode 0.998 per step;
    # the Riccati residuals of the rounding check are 1e-8 to 3e-7 of |P|).
    residual = a @ X @ a.T - X + q
    assert np.abs(residual).max() <= 1e-5 * np.abs(X).max()
    wrong = a.T @ X @ a - X + q  # the transposed equation's residual: not solved
    assert np.abs(wrong).max() > 1e-3 * np.abs(X).max()


def test_stein_below_ten_states_is_scipy_direct_method():
    rng = np.random.default_rng(3)
    a = 0.3 * rng.normal(size=(6, 6))
    q = rng.normal(size=(6, 6))
    q = q @ q.T
    X = stein(a, q)
    assert np.array_equal(X, scipy.linalg.solve_discrete_lyapunov(a, q, method="direct"))
    np.testing.assert_allclose(a @ X @ a.T - X + q, 0.0, atol=1e-12 * np.abs(X).max())


def test_continuous_lyapunov_is_scipy_bit_for_bit_and_solves_its_equation():
    """On the bank's bogie model (22 states, the Table 1 bogie with damper 21 at 0.4)."""
    ss = state_space(BogieParameters(), DamperState({"21": 0.4}))
    A = ss.A
    W = ss.B @ ss.B.T
    X = continuous_lyapunov(A, -W)
    assert np.array_equal(X, scipy.linalg.solve_continuous_lyapunov(A, -W))
    residual = A @ X + X @ A.T + W
    assert np.abs(residual).max() <= 1e-9 * np.abs(A).max() * np.abs(X).max()


@pytest.mark.parametrize("a, q, match", [
    (np.eye(3), np.eye(4), "shape"),
    (np.ones((2, 3)), np.ones((2, 3)), "shape"),
    (np.eye(3, dtype=np.float32), np.eye(3), "float64"),
    (np.full((3, 3), np.nan), np.eye(3), "finite"),
])
def test_solvers_refuse_bad_input(a, q, match):
    for solve in (continuous_lyapunov, stein):
        with pytest.raises(ParameterError, match=match):
            solve(a, q)


def _bank_filters():
    det = KalmanDetector().fit()
    keys = det._bank_keys(140.0, 100.0, (1.01, 0.7e-3, 0.02))
    return [steady_state_filter(filter_model(*keys[i])) for i in (0, 3, 12, 21, 29)]


def _lfilter_innovations(filt, y):
    """The innovations mode by mode, each mode a first-order recursion run by lfilter."""
    g = filt.forcing @ y  # (modes, n): g[k] drives z[k + 1]
    z = np.zeros_like(g)
    z[:, 1:] = [scipy.signal.lfilter([1.0], [1.0, -mu], gk[:-1])
                for mu, gk in zip(filt.mu, g)]
    return y - (filt.output @ z).real


@pytest.mark.parametrize("n", [1100, 5000, 12345])
def test_chunked_modal_pass_is_the_one_chunk_pass_bit_for_bit(monkeypatch, n):
    """Rows of blocks a few at a time (17-208 blocks of 64 samples, padded to whole
    multiples of 16: BLAS's row kernels) give the bits of one product over all rows;
    and both equal the sequential recursion within rounding."""
    filters = _bank_filters()
    y = np.random.default_rng(n).normal(0.0, 0.3, size=(4, n))
    chunked = modal_innovations(filters, y)
    monkeypatch.setattr(kalman, "_CHUNK_BYTES", 1 << 40)  # every row of blocks at once
    whole = modal_innovations(filters, y)
    for a, b in zip(chunked, whole):
        assert np.array_equal(a, b)
    for filt, nu in zip(filters[:2], chunked):
        np.testing.assert_allclose(nu, _lfilter_innovations(filt, y), rtol=0,
                                   atol=1e-12 * np.abs(y).max())
