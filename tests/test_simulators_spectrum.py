"""TrackSpectrum: the PSD, its rational factor and its constant agree with each other
and with the paper's eq. (39)-(41), checked by independent routes."""

import math

import numpy as np
import pytest
import scipy.integrate

from damperwatch.simulators.spectrum import CROSS_LEVEL, OMEGA_C, OMEGA_R, VERTICAL
from damperwatch.simulators.track import TrackSettings, cross_level_psd, vertical_psd

W = np.geomspace(1e-3, 10.0, 200)


@pytest.mark.parametrize("spectrum", [VERTICAL, CROSS_LEVEL], ids=lambda s: s.name)
def test_rational_factor_squared_is_the_psd(spectrum):
    num, den = spectrum.rational_factor()
    H = np.polyval(num, 1j * W) / np.polyval(den, 1j * W)
    np.testing.assert_allclose(np.abs(H) ** 2, spectrum.psd(W, 1.0), rtol=1e-12)
    # Stable and minimum phase: poles (and any zero) in the closed left half plane.
    assert np.all(np.roots(den).real < 0)
    assert np.all(np.roots(num).real <= 0) if len(num) > 1 else True


@pytest.mark.parametrize("spectrum", [VERTICAL, CROSS_LEVEL], ids=lambda s: s.name)
@pytest.mark.parametrize("sigma", [0.5e-3, 1.4e-3, 2.3e-3])
def test_constant_gives_sigma_over_3_to_25_m(spectrum, sigma):
    # eq. (40)-(41): sigma^2 = (1 / 2 pi) int_{2pi/25}^{2pi/3} PSD dW, by quadrature.
    A = spectrum.constant(sigma)
    variance = scipy.integrate.quad(lambda w: float(spectrum.psd(w, A)), 2 * math.pi / 25,
                                    2 * math.pi / 3, epsabs=0, epsrel=1e-12)[0] / (2 * math.pi)
    assert math.sqrt(variance) == pytest.approx(sigma, rel=1e-9)


def test_vertical_is_eq_39_and_cross_level_its_high_passed_form():
    A = 3.1e-7
    paper = A * OMEGA_C**2 / ((W**2 + OMEGA_R**2) * (W**2 + OMEGA_C**2))
    np.testing.assert_allclose(VERTICAL.psd(W, A), paper, rtol=1e-14)
    np.testing.assert_allclose(vertical_psd(W, A), paper, rtol=1e-14)
    np.testing.assert_allclose(CROSS_LEVEL.psd(W, A), paper * W**2 / (W**2 + 0.4380**2),
                               rtol=1e-14)
    np.testing.assert_allclose(cross_level_psd(W, A), CROSS_LEVEL.psd(W, A), rtol=0)


def test_track_amplitudes_come_from_the_spectrum_objects():
    t = TrackSettings(sigma=1.7e-3, cross_level_sigma=0.6e-3)
    w = t.wavenumbers
    dw = w[1] - w[0]
    np.testing.assert_array_equal(
        t.amplitudes, np.sqrt(VERTICAL.psd(w, VERTICAL.constant(1.7e-3)) * dw / math.pi))
    np.testing.assert_array_equal(
        t.cross_level_amplitudes,
        np.sqrt(CROSS_LEVEL.psd(w, CROSS_LEVEL.constant(0.6e-3)) * dw / math.pi))
    assert CROSS_LEVEL.white_noise_intensity(0.0) == 0.0
    assert VERTICAL.white_noise_intensity(1e-3) == pytest.approx(0.5 * VERTICAL.constant(1e-3))


@pytest.mark.parametrize("spectrum, make", [(VERTICAL, "vertical_filter"),
                                            (CROSS_LEVEL, "cross_level_filter")],
                         ids=["vertical", "cross-level"])
def test_the_detectors_shaping_filters_agree_with_the_spectrum_objects(spectrum, make):
    # The API detectors/shaping.py can switch to: same factor, same intensity, same PSD.
    from damperwatch.detectors import shaping

    sigma = 1.2e-3
    filt = getattr(shaping, make)(sigma)
    assert filt.intensity == spectrum.white_noise_intensity(sigma)
    np.testing.assert_allclose(filt.psd(W), spectrum.psd(W, spectrum.constant(sigma)),
                               rtol=1e-9)
    if spectrum is CROSS_LEVEL:
        assert shaping.cross_level_constant(sigma) == CROSS_LEVEL.constant(sigma)
