"""The fast numerical paths against plain ones: chirp-z sums against direct summation,
the blocked modal scan against the step-by-step recurrence, the frame mapping against
the full output matrix, and a whole record against ``method="recurrence"``."""

import math

import numpy as np
import pytest

from damperwatch.simulators import (
    BogieParameters,
    DamperState,
    TrackSettings,
    simulate,
    synthesise,
)
from damperwatch.simulators.sinusoids import (
    BLOCK_FFT_LENGTH,
    cosine_sum,
    cosine_sum_direct,
    fft_length,
)

K = np.linspace(2 * math.pi / 120, 2 * math.pi / 3, 300)  # the paper's wavenumbers [rad/m]


@pytest.mark.parametrize("n", [1, 7, BLOCK_FFT_LENGTH - 299, BLOCK_FFT_LENGTH - 298, 9001])
def test_cosine_sum_equals_direct_summation(n):
    rng = np.random.default_rng(n)
    coeffs = rng.standard_normal((3, K.size)) + 1j * rng.standard_normal((3, K.size))
    speed = 60 / 3.6  # the slowest speed of the benchmark: the longest chirps
    got = cosine_sum(coeffs, speed * K, 2.7, 1 / 500, n)
    ref = cosine_sum_direct(coeffs, speed * K, 2.7, 1 / 500, n)
    scale = np.sqrt(np.mean(cosine_sum_direct(coeffs, speed * K, 0.0, 1 / 500, 4000) ** 2))
    assert got.shape == (3, n)
    assert np.max(np.abs(got - ref)) < 1e-10 * scale


def test_cosine_sum_writes_into_a_slice_of_a_record():
    rng = np.random.default_rng(3)
    coeffs = rng.standard_normal((2, K.size)) + 1j * rng.standard_normal((2, K.size))
    record = np.full((2, 12000), np.nan)
    out = cosine_sum(coeffs, K, -2.5, 0.04, 11000, out=record[:, 1000:])
    assert out.base is record or out is record[:, 1000:] or np.shares_memory(out, record)
    assert np.isnan(record[:, :1000]).all()
    ref = cosine_sum_direct(coeffs, K, -2.5, 0.04, 11000)
    assert np.max(np.abs(record[:, 1000:] - ref)) < 1e-10 * np.abs(ref).max()


def test_two_terms_and_one_term():
    k = np.array([1.0, 1.5])
    got = cosine_sum(np.array([[1.0, 2j]]), k, 0.3, 0.1, 50)
    s = 0.3 + 0.1 * np.arange(50)
    np.testing.assert_allclose(got[0], np.cos(s) - 2 * np.sin(1.5 * s), atol=1e-13)
    one = cosine_sum(np.array([[2.0 + 0j]]), np.array([0.7]), 0.0, 0.5, 20)
    np.testing.assert_allclose(one[0], 2 * np.cos(0.7 * 0.5 * np.arange(20)), atol=1e-13)


@pytest.mark.parametrize("target", [1, 2, 7, 300, 4095, 4097, 60300])
def test_fft_length_is_the_smallest_5_smooth_length(target):
    def smooth(n):
        for p in (2, 3, 5):
            while n % p == 0:
                n //= p
        return n == 1

    got = fft_length(target)
    assert got >= target and smooth(got)
    assert not any(smooth(m) for m in range(target, got))


def test_modal_scan_equals_the_step_by_step_recurrence():
    from damperwatch.simulators.simulate import _modal_scan, _recurrence

    rec = _recurrence(BogieParameters(), DamperState({"12": 0.0}), 1 / 500)
    lam_dt = rec.lam * rec.dt
    rng = np.random.default_rng(5)
    for n in (1, 16, 17, 300, 5000):
        f = rng.standard_normal((lam_dt.size, n)) + 1j * rng.standard_normal((lam_dt.size, n))
        z = _modal_scan(lam_dt, f)
        ref = np.zeros((lam_dt.size, n + 1), dtype=complex)
        mu = np.exp(lam_dt)
        for m in range(n):
            ref[:, m + 1] = mu * ref[:, m] + f[:, m]
        assert np.max(np.abs(z - ref)) < 1e-12 * np.abs(ref).max(), n


def test_the_points_follow_the_rigid_frame():
    """The closed form synthesises bounce, pitch and roll of the frame and maps them
    onto the five points: the map must reproduce the full output matrix."""
    from damperwatch.simulators.simulate import _recurrence

    rec = _recurrence(BogieParameters(), DamperState({"21": 0.3}), 1 / 500)
    assert rec.kinematics.shape == (5, 3)
    np.testing.assert_allclose(rec.kinematics @ rec.frame_C, rec.modal_C, rtol=0,
                               atol=1e-12 * np.abs(rec.modal_C).max())
    np.testing.assert_allclose(rec.kinematics @ rec.frame_D, rec.feedthrough, rtol=0,
                               atol=1e-12 * np.abs(rec.feedthrough).max())


def test_a_whole_2_km_record_agrees_with_the_recurrence():
    """The dataset path (chirp-z closed form over many blocks, frame mapping, blocked
    scan) against the cubic-hold recurrence over every sample of a benchmark record, at
    the fastest speed of the benchmark (largest phase step): the two exact solutions
    agree to the cubic hold's accuracy, the tolerance the simulate docs give."""
    profile = synthesise(TrackSettings(length=2000.0, cross_level_sigma=0.5e-3), seed=3)
    damper = DamperState({"11": 0.2}, stiffness={"22": 0.97})
    fast = simulate(160.0, damper, track=profile)
    slow = simulate(160.0, damper, track=profile, method="recurrence")
    scale = np.sqrt(np.mean(slow.analysed() ** 2, axis=1, keepdims=True))
    assert np.max(np.abs(fast.accelerations - slow.accelerations) / scale) < 1e-4
