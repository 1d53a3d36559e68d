"""Track irregularities: eq. (39)-(44), the band standard deviation, fast evaluation.

The band standard deviation is measured on the synthesised profile itself: a
long profile is evaluated by direct summation, band-passed to 3-25 m by FFT,
and its standard deviation compared with sigma.  The tolerance is the
discretisation error of eq. (42) (a Riemann sum of the PSD with step dOmega),
computed here, plus a small allowance for spectral leakage at the band edges.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.integrate

from damperwatch.simulators import TrackSettings, synthesise
from damperwatch.simulators.track import (
    QUALITY_SIGMA,
    UIC518_SIGMA,
    quality_constant,
    smoothing,
    vertical_psd,
)

OMEGA_C, OMEGA_R = 0.8246, 0.0206  # rad/m, as printed after eq. (39)
BAND = (2 * math.pi / 25.0, 2 * math.pi / 3.0)  # rad/m
LEAKAGE = 0.005  # relative, in the standard deviation (rectangular window, >= 20 bins per dOmega)


def _paper_psd(w, A):
    return A * OMEGA_C**2 / ((w**2 + OMEGA_R**2) * (w**2 + OMEGA_C**2))


def _I0():
    return scipy.integrate.quad(
        lambda w: 1.0 / ((w**2 + OMEGA_R**2) * (w**2 + OMEGA_C**2)), *BAND, epsabs=0,
        epsrel=1e-13)[0]


def band_std(y: np.ndarray, dx: float, band=(3.0, 25.0)) -> float:
    """Standard deviation of the 3-25 m wavelength content of a profile sampled at dx [m]."""
    Y = np.fft.rfft(y - y.mean())
    f = np.fft.rfftfreq(y.size, dx)  # cycles per metre
    Y[(f < 1 / band[1]) | (f > 1 / band[0])] = 0.0
    return float(np.std(np.fft.irfft(Y, y.size)))


def riemann_tolerance(settings: TrackSettings, shape=_paper_psd) -> float:
    """Relative error bound of sqrt(sum PSD(Omega_p) dOmega) against sqrt(integral).

    The PSD decreases monotonically over the band, so a Riemann sum with step
    dOmega differs from the integral by at most dOmega * PSD(band start); halve
    it for the square root.
    """
    w = settings.wavenumbers
    dw = w[1] - w[0]
    integral = scipy.integrate.quad(lambda x: shape(x, 1.0), *BAND)[0]
    return 0.5 * dw * shape(BAND[0], 1.0) / integral


def test_quality_constant_from_eq_40_41():
    for sigma in (QUALITY_SIGMA["QN1"], QUALITY_SIGMA["QN2"], 0.9e-3):
        A = 2 * math.pi * sigma**2 / (OMEGA_C**2 * _I0())
        assert quality_constant(sigma) == pytest.approx(A, rel=1e-10)
    # The PSD is eq. (39) with those constants.
    w = np.array([0.05, 0.3, 1.0, 2.0])
    np.testing.assert_allclose(vertical_psd(w, 2.5e-7), _paper_psd(w, 2.5e-7), rtol=1e-14)


def test_uic518_values_quoted_by_the_paper():
    assert QUALITY_SIGMA == {"QN1": 1.4e-3, "QN2": 1.7e-3}
    rows = [UIC518_SIGMA[k] for k in sorted(UIC518_SIGMA)]
    for slower, faster in itertools.pairwise(rows):
        assert faster["QN1"] < slower["QN1"] and faster["QN2"] < slower["QN2"]
    assert all(r["QN2"] > r["QN1"] for r in rows)


def test_paper_amplitudes_eq_42():
    s = TrackSettings()
    w = s.wavenumbers
    assert w.size == 300
    assert w[0] == pytest.approx(2 * math.pi / 120) and w[-1] == pytest.approx(2 * math.pi / 3)
    np.testing.assert_allclose(np.diff(w), w[1] - w[0], rtol=1e-9)
    A = 2 * math.pi * s.sigma**2 / (OMEGA_C**2 * _I0())
    np.testing.assert_allclose(s.amplitudes, np.sqrt(_paper_psd(w, A) * (w[1] - w[0]) / math.pi),
                               rtol=1e-10)


def test_riemann_tolerance_is_meaningful():
    tol = riemann_tolerance(TrackSettings())
    # small enough to catch a factor 2 or 2 pi, large enough for the eq. (42) discretisation
    assert 0.002 < tol < 0.05


def test_paper_profile_band_std_equals_sigma():
    s = TrackSettings()  # QN1, 1.4 mm
    profile = synthesise(s, seed=1)
    dx = 0.5
    x = np.arange(s.smoothing_length, s.smoothing_length + 20_000.0, dx)  # smoothing f = 1
    eta = profile.evaluate(x)
    tol = riemann_tolerance(s) + LEAKAGE
    for rail in eta:
        assert band_std(rail, dx) == pytest.approx(s.sigma, rel=tol)
    np.testing.assert_array_equal(eta[0], eta[1])  # the paper: both rails alike


def test_gaussian_profile_band_std_equals_sigma_on_average():
    s = TrackSettings(synthesis="gaussian", sigma=QUALITY_SIGMA["QN2"])
    dx, n_seeds = 1.0, 40
    x = np.arange(s.smoothing_length, s.smoothing_length + 3000.0, dx)
    variances = [band_std(synthesise(s, seed).evaluate(x)[0], dx) ** 2 for seed in range(n_seeds)]
    # Each realisation's band variance is sum_p |a_p|^2 / 2 with |a_p|^2 ~ U_p^2 Exp(1):
    # its relative spread is sqrt(sum U^4) / sum U^2.
    w, U = s.wavenumbers, s.amplitudes
    inband = (w >= BAND[0]) & (w <= BAND[1])
    spread = math.sqrt(np.sum(U[inband] ** 4)) / np.sum(U[inband] ** 2)
    assert np.std(variances) / np.mean(variances) == pytest.approx(spread, rel=0.5)
    tol_var = 4 * spread / math.sqrt(n_seeds) + 2 * (riemann_tolerance(s) + LEAKAGE)
    assert np.mean(variances) == pytest.approx(s.sigma**2, rel=tol_var)


def _cross_shape(w, A):
    Os = 0.438
    return _paper_psd(w, A) * w**2 / (w**2 + Os**2)


def test_cross_level_band_std_equals_its_sigma():
    s = TrackSettings(cross_level_sigma=0.9e-3)
    profile = synthesise(s, seed=4)
    dx = 0.5
    x = np.arange(s.smoothing_length, s.smoothing_length + 20_000.0, dx)
    eta = profile.evaluate(x)
    tol = riemann_tolerance(s, _cross_shape) + LEAKAGE
    assert band_std(eta[1] - eta[0], dx) == pytest.approx(s.cross_level_sigma, rel=tol)
    # the vertical level (mean of the rails) keeps its own sigma
    assert band_std(0.5 * (eta[0] + eta[1]), dx) == pytest.approx(
        s.sigma, rel=riemann_tolerance(s) + LEAKAGE)


def test_cross_level_spectrum_is_the_erri_b176_shape():
    """Cross-level amplitudes follow Phi_v * W^2 / (W^2 + Os^2), Os = 0.438 rad/m."""
    s = TrackSettings(cross_level_sigma=1e-3)
    w = s.wavenumbers
    ratio = s.cross_level_amplitudes**2 / s.amplitudes**2
    shape = w**2 / (w**2 + 0.438**2)
    np.testing.assert_allclose(ratio / ratio[-1], shape / shape[-1], rtol=1e-3)


def test_wheel_inputs_equal_direct_summation_with_rear_delay():
    s = TrackSettings(cross_level_sigma=0.7e-3, synthesis="gaussian")
    profile = synthesise(s, seed=8)
    V, a_b = 140 / 3.6, 1.25
    for t0, n in ((0.0, 9000), (0.731, 1500)):
        time = t0 + np.arange(n) / 400.0  # > 2 chirp-z blocks; covers x < 0, x < L0, x > L0
        u, udot = profile.wheel_inputs(time, V, 2 * a_b)
        front, rear = profile.evaluate(V * time), profile.evaluate(V * time - 2 * a_b)
        ref = np.vstack([front, rear])
        np.testing.assert_allclose(u, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
        # Rate: central difference of the direct sum over +/- 10 us, at every 7th instant.
        h, t = 1e-5, time[::7]
        fd = np.vstack([
            profile.evaluate(V * (t + h)) - profile.evaluate(V * (t - h)),
            profile.evaluate(V * (t + h) - 2 * a_b) - profile.evaluate(V * (t - h) - 2 * a_b),
        ]) / (2 * h)
        np.testing.assert_allclose(udot[:, ::7], fd, rtol=0, atol=1e-6 * np.abs(fd).max())
    # The rear wheels do not move before the rear wheelset reaches x = 0.
    assert np.all(u[2:, V * time - 2 * a_b <= 0] == 0)


def test_seeds_reproduce_and_differ():
    for synthesis in ("paper", "gaussian"):
        s = TrackSettings(synthesis=synthesis, cross_level_sigma=0.5e-3)
        a, b, c = synthesise(s, 5), synthesise(s, 5), synthesise(s, 6)
        np.testing.assert_array_equal(a.vertical, b.vertical)
        np.testing.assert_array_equal(a.cross_level, b.cross_level)
        assert not np.allclose(a.vertical, c.vertical)
        assert not np.allclose(a.cross_level, c.cross_level)
        # switching the cross-level on does not change the vertical level of a seed
        plain = synthesise(TrackSettings(synthesis=synthesis), 5)
        np.testing.assert_array_equal(plain.vertical, a.vertical)
    # the paper's synthesis keeps the amplitudes U_p and only draws phases
    p = synthesise(TrackSettings(), 2)
    np.testing.assert_allclose(np.abs(p.vertical), TrackSettings().amplitudes, rtol=1e-12)


def test_smoothing_eq_44():
    L0 = 100.0
    x = np.array([-5.0, 0.0, 50.0, 100.0, 150.0])
    f, df = smoothing(x, L0)
    np.testing.assert_allclose(f, [0.0, 0.0, 0.5, 1.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(df, [0.0, 0.0, 30 / 16 / L0, 0.0, 0.0], atol=1e-15)
    s = np.linspace(0, 1, 101)
    np.testing.assert_allclose(smoothing(s * L0, L0)[0], 6 * s**5 - 15 * s**4 + 10 * s**3,
                               atol=1e-15)
    # the derivative is the derivative
    xs = np.linspace(1.0, 99.0, 50)
    h = 1e-4
    fd = (smoothing(xs + h, L0)[0] - smoothing(xs - h, L0)[0]) / (2 * h)
    np.testing.assert_allclose(smoothing(xs, L0)[1], fd, rtol=1e-6)
    # and the profile is zero before the wheel enters, exactly f times the raw sum inside
    profile = synthesise(TrackSettings(), 0)
    xin = np.array([-1.0, 0.0, 10.0, 60.0, 200.0])
    np.testing.assert_allclose(profile.evaluate(xin),
                               smoothing(xin, L0)[0] * profile.unsmoothed(xin), rtol=1e-14)


# Periodicity: a sum of evenly spaced lines repeats every 2 pi / dOmega -------------------

def _spacing_period(n: int, lam_min: float = 3.0, lam_max: float = 120.0) -> float:
    """2 pi / dOmega of n evenly spaced wavenumbers over [2 pi / lam_max, 2 pi / lam_min]."""
    return (n - 1) / (1.0 / lam_min - 1.0 / lam_max)


def test_the_paper_track_repeats_every_920_m():
    s = TrackSettings(synthesis="gaussian")  # 300 components over 3-120 m
    assert s.component_count == 300
    assert s.period == pytest.approx(_spacing_period(300), rel=1e-12)
    assert 919.0 < s.period < 921.0
    # The lines are 2 pi / P apart, so over any window of one period P their cross terms
    # vanish: every period holds the same energy, sum |a_p|^2 / 2, whatever the window
    # (the carrier Omega_0 P is not a multiple of 2 pi, so the profile itself comes back
    # phase-shifted, not equal; the omitted sum-frequency terms are ~1/(Omega_0 P)).
    p = synthesise(s, seed=3)
    dx = s.period / 4000
    energy = [np.mean(p.evaluate(np.arange(4000) * dx + start)[0] ** 2)
              for start in (150.0, 150.0 + s.period, 777.0 + 3 * s.period)]
    expected = np.sum(np.abs(p.vertical) ** 2) / 2
    np.testing.assert_allclose(energy, expected, rtol=1e-2)
    # A track that does not repeat holds a different energy in each of those windows.
    q = synthesise(TrackSettings(synthesis="gaussian", length=5000.0, n_components=None), 3)
    other = [np.mean(q.evaluate(np.arange(4000) * dx + start)[0] ** 2)
             for start in (150.0, 150.0 + s.period, 777.0 + 3 * s.period)]
    assert np.ptp(other) / np.mean(other) > 0.05


def test_auto_components_do_not_repeat_within_the_length():
    s = TrackSettings(synthesis="gaussian", length=10_000.0, n_components=None)
    assert s.period >= s.length
    assert s.component_count == pytest.approx(10_000.0 * (1 / 3 - 1 / 120) + 1, abs=1)
    assert s.wavenumbers[1] - s.wavenumbers[0] <= 2 * math.pi / s.length * (1 + 1e-12)
    with pytest.raises(Exception, match="n_components"):
        TrackSettings(n_components=1)


def test_band_variance_averages_down_with_length_only_without_repeats():
    """Relative scatter over seeds of a record's 3-25 m band variance: ~1/sqrt(L) for a
    track that does not repeat (a stationary process), flat beyond one period for 300
    components (the record runs over the same 920 m again)."""
    dx, n_seeds = 2.0, 16  # 2 m samples resolve the 3 m wavelengths

    def spread(length: float, n_components, seeds=range(n_seeds)) -> float:
        s = TrackSettings(synthesis="gaussian", length=length, n_components=n_components)
        x = np.arange(s.smoothing_length, s.smoothing_length + length, dx)
        v = [band_std(synthesise(s, seed).evaluate(x)[0], dx) ** 2 for seed in seeds]
        return float(np.std(v) / np.mean(v))

    auto = spread(800.0, None) / spread(3200.0, None)  # expected sqrt(4) = 2
    fixed = spread(800.0, 300) / spread(3200.0, 300)  # expected ~1
    assert 1.3 < auto < 3.1
    assert 0.6 < fixed < 1.5
