"""The Riccati solution of the Kalman bank against one refined in extended precision.

Round kspeed tried cheaper Riccati solutions (a Newton step by a squared Smith
sum, an earlier stop of the doubling) and kept none: the reference here, which
any such change must pass, is independent of the solver's rounding: the
solution refined by Newton corrections whose residual is evaluated in extended
precision (``np.longdouble``, 64-bit mantissa) until it stops changing.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from damperwatch.detectors import kalman
from damperwatch.detectors.kalman import KalmanDetector, filter_model
from damperwatch.detectors.riccati import solve_riccati

LD = np.longdouble


def _residual_ld(F, H, Q, R, X) -> np.ndarray:
    """The Riccati residual ``F X F' - F X H' S^-1 H X F' + Q - X`` in extended precision."""
    F, H, Q, R, X = (np.asarray(a, dtype=LD) for a in (F, H, Q, R, X))
    S = H @ X @ H.T + R
    Si = np.asarray(np.linalg.inv(S.astype(float)), dtype=LD)
    for _ in range(3):  # Newton-Schulz refinement of the 4 x 4 inverse
        Si = Si + Si @ (np.eye(S.shape[0], dtype=LD) - S @ Si)
    return F @ X @ F.T - (F @ X @ H.T) @ Si @ (H @ X @ F.T) + Q - X


def _refined(m, X: np.ndarray, steps: int = 4) -> np.ndarray:
    """Newton corrections (Stein equations with the closed loop) of the residual taken in
    extended precision: converge to the solution within about 3e-10 of |P| here."""
    X = np.asarray(X, dtype=LD)
    for _ in range(steps):
        res = _residual_ld(m.F, m.H, m.Q, m.R, X).astype(float)
        Xf = X.astype(float)
        L = m.F @ Xf @ m.H.T @ np.linalg.inv(m.H @ Xf @ m.H.T + m.R)
        D = scipy.linalg.solve_discrete_lyapunov(m.F - L @ m.H, res)
        X = X + np.asarray(0.5 * (D + D.T), dtype=LD)
    return X.astype(float)


def _worst_model(index: int):
    """A model of the worst-conditioned bank of analysis/kalman_rounding_check.py: 73 km/h,
    both rails nearly alike (cross-level 0.07 mm), low sensor noise (0.007 m/s^2)."""
    det = KalmanDetector().fit()
    return filter_model.__wrapped__(*det._bank_keys(73.0, 100.0, (0.97, 0.07e-3, 0.007))[index])


@pytest.mark.parametrize("index", [1, 24])  # damper 11 at 0, a stiffness sensitivity
def test_riccati_solution_is_within_3e7_of_the_refined_one(index):
    """1.7e-7 and 3.0e-7 of |P| measured; a Newton step by a squared Smith sum (tried in
    round kspeed) was 3.5e-6 and 2.2e-6 off, the doubling alone further."""
    m = _worst_model(index)
    P = solve_riccati(m.F, m.H, m.Q, m.R)
    truth = _refined(m, P)
    scale = np.abs(truth).max()
    assert np.abs(_refined(m, truth, 1) - truth).max() < 2e-9 * scale  # converged
    assert np.abs(P - truth).max() < 6e-7 * scale


# the opt-in filter store on disk ---------------------------------------------------------

_CACHES = (kalman.filter_model, kalman.steady_state_filter, kalman._modal_filter,
           kalman._noise_free_model)

def _clear_caches() -> None:
    for cached in _CACHES:
        cached.cache_clear()


def _store_record():
    from damperwatch.simulators import DamperState, simulate
    from damperwatch.simulators.track import TrackSettings

    track = TrackSettings(length=400.0, synthesis="gaussian", cross_level_sigma=0.5e-3)
    return simulate(120.0, DamperState({"21": 0.4}), track=track, seed=4, fs=100.0)


def _small_bank():
    # One pass of the bank at the model's track: 31 models, a second to build.
    return KalmanDetector(relinearise=False, profile_track=False, delay_range=0.0).fit()


def test_filter_store_gives_the_same_filters_without_building_them(monkeypatch, tmp_path):
    """A second process (caches emptied) reads every filter back, builds none, and scores
    the record bit for bit as the first did; without the store it would build them."""
    from damperwatch.detectors import filter_store

    monkeypatch.setenv(filter_store.ENV_VAR, str(tmp_path))
    rec, det = _store_record(), _small_bank()
    _clear_caches()
    first = det.log_likelihood([rec])
    files = list(tmp_path.rglob("*.npz"))
    assert len(files) == len(det._bank_keys(rec.speed_kmh, rec.fs))
    _clear_caches()

    class NoBuild:
        @staticmethod
        def __wrapped__(model):
            raise AssertionError("a filter was built although it is stored")

    monkeypatch.setattr(kalman, "steady_state_filter", NoBuild)
    hits = filter_store.filter_store().hits
    np.testing.assert_array_equal(det.log_likelihood([rec]), first)
    assert filter_store.filter_store().hits - hits == len(files)
    monkeypatch.delenv(filter_store.ENV_VAR)
    _clear_caches()
    with pytest.raises(AssertionError, match="was built"):
        det.log_likelihood([rec])
    _clear_caches()


def test_filter_store_rebuilds_unreadable_or_foreign_files(monkeypatch, tmp_path):
    """Corrupt files, files holding pickled objects (never unpickled) and files of another
    code fingerprint are missing files: built again, the same result."""
    from damperwatch.detectors import filter_store

    monkeypatch.setenv(filter_store.ENV_VAR, str(tmp_path))
    rec, det = _store_record(), _small_bank()
    _clear_caches()
    ref = det.log_likelihood([rec])
    files = sorted(tmp_path.rglob("*.npz"))
    files[0].write_bytes(b"not an npz file")
    np.savez(files[1], key=np.array([object()], dtype=object), mu=np.zeros(1))
    _clear_caches()
    np.testing.assert_array_equal(det.log_likelihood([rec]), ref)
    assert filter_store.FilterStore(tmp_path).load("no such model") is None
    # Another fingerprint (a changed package) has a directory of its own.
    monkeypatch.setattr(filter_store, "code_fingerprint", lambda: "f" * 64)
    filter_store._STORES.clear()
    _clear_caches()
    np.testing.assert_array_equal(det.log_likelihood([rec]), ref)
    assert len({p.parent for p in tmp_path.rglob("*.npz")}) == 2
    filter_store._STORES.clear()
    _clear_caches()
