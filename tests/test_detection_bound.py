"""The detection bound: spectra, Whittle moments, the NP power and the least-favourable
member, each against an independent route (closed forms, the simulator's own closed-form
RMS, Monte Carlo on the package's records)."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.signal.windows import hann
from scipy.stats import norm

from damperwatch.datasets.generate import record_for
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.detectors.detection_bound import (
    DEFAULT_PANEL_HZ,
    HealthyFamily,
    LlrMoments,
    RecordModel,
    analysed_duration,
    faulty_model,
    least_favourable,
    llr_moments,
    np_power,
    spectral_matrix,
    whittle_frequencies,
    whittle_llr,
)
from damperwatch.exceptions import ParameterError
from damperwatch.simulators.parameters import BogieParameters
from damperwatch.simulators.simulate import expected_rms
from damperwatch.simulators.track import TrackSettings

CORNER_POINTS = ("B11", "B12", "B21", "B22")


def test_identical_processes_have_zero_divergence_and_power_alpha():
    model = RecordModel(speed_kmh=120.0)
    m = llr_moments(model, model, 200.0, 10.0, CORNER_POINTS)
    assert m.kl_01 == pytest.approx(0.0, abs=1e-9)
    assert m.kl_10 == pytest.approx(0.0, abs=1e-9)
    assert m.var_0 == pytest.approx(0.0, abs=1e-9)
    assert np_power(m, 0.01) == pytest.approx(0.01, abs=1e-6)


def test_divergences_are_positive_and_scale_with_the_record_length():
    healthy, faulty = RecordModel(speed_kmh=100.0), faulty_model("21", 0.8, 100.0)
    m1 = llr_moments(healthy, faulty, 200.0, 7.0, CORNER_POINTS)
    m2 = llr_moments(healthy, faulty, 200.0, 21.0, CORNER_POINTS)
    assert m1.kl_01 > 0 and m1.kl_10 > 0 and m1.var_0 > 0 and m1.var_1 > 0
    for a, b in [
        (m1.kl_01, m2.kl_01),
        (m1.kl_10, m2.kl_10),
        (m1.var_0, m2.var_0),
        (m1.var_1, m2.var_1),
    ]:
        assert b == pytest.approx(3 * a, rel=1e-12)
    scaled = m1.scaled(21.0)
    assert scaled.kl_01 == pytest.approx(m2.kl_01, rel=1e-12)
    assert np_power(scaled) == pytest.approx(np_power(m2), abs=1e-9)


def test_white_noise_against_the_closed_form_gaussian_kl():
    # Track negligible (sigma 1e-9 m): white noise of variances s0^2 and s1^2 per sample.
    # For N iid real Gaussian samples KL(0||1) = N/2 (r - 1 - ln r), r = s0^2/s1^2, and
    # the LLR's variance under H0 is N/2 (r - 1)^2 (var x^2 = 2 s0^4).
    fs, duration = 100.0, 30.0
    h = RecordModel(speed_kmh=80.0, sigma=1e-9, cross_level=0.0, noise_abs=0.10, noise_rel=0)
    f = RecordModel(speed_kmh=80.0, sigma=1e-9, cross_level=0.0, noise_abs=0.12, noise_rel=0)
    m = llr_moments(h, f, fs, duration, ("B",))
    n, r = duration * fs, (0.10 / 0.12) ** 2
    assert m.kl_01 == pytest.approx(n / 2 * (r - 1 - math.log(r)), rel=1e-6)
    assert m.kl_10 == pytest.approx(n / 2 * (1 / r - 1 + math.log(r)), rel=1e-6)
    assert m.var_0 == pytest.approx(n / 2 * (r - 1) ** 2, rel=1e-6)
    assert m.var_1 == pytest.approx(n / 2 * (1 / r - 1) ** 2, rel=1e-6)


@pytest.mark.parametrize("cross_level", [0.0, 0.6e-3])
def test_spectral_matrix_integrates_to_the_simulators_closed_form_rms(cross_level):
    # expected_rms sums the discrete lines U_p^2 / 2 of the synthesis: another code path.
    model = faulty_model(
        "12", 0.6, 130.0, sigma=1.3e-3, cross_level=cross_level, noise_abs=1e-9, noise_rel=0.0
    )
    fs = 200.0
    lo, hi = model.band
    f = np.linspace(lo, hi, 40001)
    s = spectral_matrix(f, model, fs)
    variance = 2 * np.trapezoid(np.einsum("fii->fi", s).real, f, axis=0)  # both signs of f
    track = TrackSettings(
        length=20000.0,
        sigma=1.3e-3,
        cross_level_sigma=cross_level,
        n_components=None,
        synthesis="gaussian",
    )
    rms = expected_rms(130.0, model.damper, model.params, track)
    np.testing.assert_allclose(np.sqrt(variance), list(rms.values()), rtol=2e-3)
    # Hermitian, and S(-f) = conj(S(f)).
    np.testing.assert_allclose(s, s.conj().transpose(0, 2, 1), atol=1e-15)
    np.testing.assert_allclose(spectral_matrix(-f[:50], model, fs), s[:50].conj(), rtol=1e-12)


def test_noise_far_above_the_signal_leaves_power_alpha():
    loud = {"noise_abs": 500.0, "noise_rel": 0.0}
    m = llr_moments(
        RecordModel(speed_kmh=100.0, **loud),
        faulty_model("11", 0.4, 100.0, **loud),
        200.0,
        20.0,
        CORNER_POINTS,
    )
    assert np_power(m, 0.01) == pytest.approx(0.01, abs=2e-3)
    assert np_power(m, 0.01, "gaussian") == pytest.approx(0.01, abs=2e-3)


def test_quadrature_has_converged_when_the_panels_are_halved():
    h, f = RecordModel(speed_kmh=160.0), faulty_model("11", 0.8, 160.0)
    a = llr_moments(h, f, 500.0, 40.0, CORNER_POINTS)
    b = llr_moments(h, f, 500.0, 40.0, CORNER_POINTS, panel_hz=DEFAULT_PANEL_HZ / 2)
    for name in ("kl_01", "kl_10", "var_0", "var_1"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-5)


@pytest.mark.parametrize(
    "lam",
    [np.r_[np.full(60, 1.15), np.full(60, 0.9)], np.r_[np.full(200, 1.02), 300.0, 0.01]],
    ids=["many-comparable", "one-dominant"],
)
def test_saddlepoint_power_against_monte_carlo_of_the_exact_llr_law(lam):
    # Whittle's LLR is exactly sum [ln lam - (lam - 1) E] under H0 and
    # sum [ln lam - (1 - 1/lam) E] under H1 with unit exponentials E: draw it.
    rng = np.random.default_rng(5)
    dof = np.full(lam.size, 2.0)
    lam_rep = np.repeat(lam, 2)
    n = 40000
    l0 = (np.log(lam_rep) - (lam_rep - 1) * rng.standard_exponential((n, lam_rep.size))).sum(1)
    l1 = (np.log(lam_rep) - (1 - 1 / lam_rep) * rng.standard_exponential((n, lam_rep.size))).sum(1)
    empirical = np.mean(l1 > np.quantile(l0, 0.99))
    kl01 = float(dof @ (lam - 1 - np.log(lam)))
    kl10 = float(dof @ (1 / lam - 1 + np.log(lam)))
    m = LlrMoments(
        1.0,
        kl01,
        kl10,
        float(dof @ (lam - 1) ** 2),
        float(dof @ (1 / lam - 1) ** 2),
        eigenvalues=lam,
        dof=dof,
    )
    # 40000 draws: the power's sd is <= 0.0025, the 1 % quantile's adds about as much;
    # the module's own Monte Carlo (20000 draws, Gamma sums) has about 1.4 times that.
    assert np_power(m, 0.01) == pytest.approx(empirical, abs=0.015)
    assert np_power(m, 0.01, "monte-carlo") == pytest.approx(empirical, abs=0.025)


def test_gaussian_approximation_fails_where_one_bin_dominates():
    # The documented failure: a huge lambda inflates var_0 and the Gaussian threshold.
    lam = np.r_[np.full(200, 1.02), 300.0, 0.01]
    dof = np.full(lam.size, 2.0)
    m = LlrMoments(
        1.0,
        float(dof @ (lam - 1 - np.log(lam))),
        float(dof @ (1 / lam - 1 + np.log(lam))),
        float(dof @ (lam - 1) ** 2),
        float(dof @ (1 / lam - 1) ** 2),
        eigenvalues=lam,
        dof=dof,
    )
    assert np_power(m, 0.01, "gaussian") < 0.6 < 0.99 < np_power(m, 0.01)


def test_llr_moments_against_the_packages_own_records():
    # Healthy and faulty records with identical known parameters (no perturbation, exact
    # speed), as the dataset generator writes them; each record's Whittle LLR from its
    # periodogram.  A rectangular window leaks the strong track band into the weak
    # directions (means 12-14 % off, sds 1.7-2.0 times too high on 40 + 40), so the
    # periodogram is Hann-tapered: the mean is unchanged, the variance of a sum of
    # tapered quadratic forms grows by n sum w^4 / (sum w^2)^2 (35/18 for Hann).
    # Relative noise off: the expected and the realised RMS then give the same noise.
    fs, speed, n_rec = 200.0, 100.0, 100
    common = dict(
        speeds=(speed,),
        sigma=(1.6e-3,),
        synthesis=("gaussian",),
        n_components=None,
        cross_level=(0.5e-3,),
        noise_abs=0.02,
        noise_rel=0.0,
        length=500.0,
        fs=fs,
        channels=CORNER_POINTS,
    )
    healthy_spec = DatasetSpec(corners=(), healthy=True, realisations=n_rec, seed=31, **common)
    faulty_spec = DatasetSpec(
        corners=("11",), levels=(0.8,), healthy=False, realisations=n_rec, seed=32, **common
    )
    h = RecordModel(speed_kmh=speed, sigma=1.6e-3, cross_level=0.5e-3, noise_rel=0.0)
    f = faulty_model("11", 0.8, speed, sigma=1.6e-3, cross_level=0.5e-3, noise_rel=0.0)

    spectra = {}  # by record length: the healthy and the faulty lead-ins differ

    def llr(spec, i):
        x = record_for(spec, i).analysed()
        if x.shape[1] not in spectra:
            freq = whittle_frequencies(x.shape[1], fs)
            spectra[x.shape[1]] = [spectral_matrix(freq, m, fs, CORNER_POINTS) for m in (h, f)]
        return whittle_llr(x, fs, *spectra[x.shape[1]])

    l0 = np.array([llr(healthy_spec, i) for i in range(n_rec)])
    l1 = np.array([llr(faulty_spec, i) for i in range(n_rec)])
    n = record_for(healthy_spec, 0).analysed().shape[1]
    w = hann(n, sym=False)
    inflation = n * np.sum(w**4) / np.sum(w**2) ** 2
    m = llr_moments(h, f, fs, n / fs, CORNER_POINTS)
    for sample, mean, var in [(l0, m.mean_0, m.var_0), (l1, m.mean_1, m.var_1)]:
        sd = math.sqrt(var * inflation)
        # Four standard errors of the sample mean, of the sample variance (chi-square).
        assert abs(sample.mean() - mean) < 4 * sd / math.sqrt(n_rec)
        assert abs(sample.var(ddof=1) / sd**2 - 1) < 4 * math.sqrt(2 / (n_rec - 1))


def test_family_centre_is_the_nominal_bogie():
    family = HealthyFamily.from_conditions()
    faulty = faulty_model("11", 0.8, 120.0, sigma=1.6e-3, cross_level=0.5e-3)
    member = family.member(family.centre(faulty), 2.0, 120.0)
    assert member.params == BogieParameters()
    assert member.damper.damping == (1.0,) * 4 and member.damper.stiffness == (1.0,) * 4
    assert member.sigma == pytest.approx(1.6e-3) and member.cross_level == pytest.approx(0.5e-3)
    assert member.speed_kmh == 120.0
    assert family.widths["J_w"] == 0.30 and family.widths["a_b"] == 0.01
    assert family.widths["m_b"] == 0.10 and family.track_factors == (1.0, 2.0)


def test_least_favourable_member_is_no_easier_than_the_nominal_one():
    family = HealthyFamily.from_conditions()
    faulty = faulty_model("21", 0.8, 140.0)
    duration = analysed_duration(500.0, faulty)
    result = least_favourable(
        faulty, family, 200.0, duration, ("B21", "B22"), starts=1, maxiter=4, fixed={"speed": 0.0}
    )
    nominal = llr_moments(
        family.member(family.centre(faulty), 2.0, 140.0), faulty, 200.0, duration, ("B21", "B22")
    )
    assert result.moments.j_divergence <= nominal.j_divergence
    assert result.power <= result.nominal_power
    assert result.nominal_power == pytest.approx(np_power(nominal), abs=1e-12)
    assert np.all(np.abs(result.x) <= 1) and result.x[family.names.index("speed")] == 0.0


def test_bad_inputs_are_rejected():
    with pytest.raises(ParameterError, match="points"):
        spectral_matrix(np.array([1.0]), RecordModel(), 200.0, ("B33",))
    with pytest.raises(ParameterError, match="Nyquist"):
        spectral_matrix(np.array([1.0]), RecordModel(speed_kmh=160.0), 20.0)
    with pytest.raises(ParameterError, match="noise"):
        RecordModel(noise_abs=0.0, noise_rel=0.0)
    with pytest.raises(ParameterError, match="alpha"):
        np_power(llr_moments(RecordModel(), RecordModel(), 200.0, 1.0), 0.0)
    with pytest.raises(ParameterError, match="coordinate"):
        least_favourable(
            faulty_model("11", 0.8, 100.0),
            HealthyFamily.from_conditions(),
            200.0,
            10.0,
            fixed={"wheel": 0.0},
        )


def test_probit_objective_is_the_power():
    # The Gaussian formula, by hand.
    m = LlrMoments(1.0, 3.0, 4.0, 5.0, 7.0)
    z = (4.0 - (-3.0 + math.sqrt(5.0) * norm.isf(0.01))) / math.sqrt(7.0)
    assert np_power(m, 0.01, "gaussian") == pytest.approx(norm.cdf(z), rel=1e-12)


def test_faulty_member_is_the_generators_faulty_bogie():
    # The generator: the failed corner's fraction is the level itself, of the perturbed c_b.
    family = HealthyFamily.from_conditions()
    x = np.zeros(len(family.names))
    x[family.names.index("c_b")] = 0.5
    x[family.names.index("damping_21")] = 1.0
    x[family.names.index("damping_11")] = -1.0
    f = family.faulty_member(x, 1.0, 100.0, "21", 0.8)
    assert f.params.c_b == pytest.approx(BogieParameters().c_b * 1.05)
    assert f.damper.damping == pytest.approx((0.95, 1.0, 0.8, 1.0))
    assert f.params.track_factor == 1.0


def test_joint_worst_case_is_no_easier_than_the_fixed_faulty_bogie():
    from damperwatch.detectors.detection_bound import least_favourable_pair

    # One track factor keeps it to one start (the test checks the bookkeeping, not the optimum).
    family = dataclasses.replace(HealthyFamily.from_conditions(), track_factors=(2.0,))
    faulty = faulty_model("22", 0.8, 120.0)
    duration = analysed_duration(500.0, faulty)
    result, worst = least_favourable_pair(
        "22", 0.8, 120.0, family, 200.0, duration, ("B21", "B22"), maxiter=2
    )
    centres = llr_moments(RecordModel(speed_kmh=120.0), faulty, 200.0, duration, ("B21", "B22"))
    assert result.moments.j_divergence <= centres.j_divergence
    assert result.nominal_power == pytest.approx(np_power(centres), abs=1e-12)
    assert worst.damper.damping[3] == 0.8


def test_noise_scale_multiplies_each_points_noise_variance():
    # Track negligible: KL of white noise whose variance differs by the factor at B11 only.
    family = dataclasses.replace(HealthyFamily.from_conditions(), noise_tolerance=0.1)
    assert family.names[-5:] == tuple(f"noise_{p}" for p in ("B", "B11", "B12", "B21", "B22"))
    quiet = dict(sigma=1e-9, cross_level=0.0, noise_rel=0.0)
    x = family.centre(RecordModel(**quiet))
    x[family.names.index("noise_B11")] = 1.0
    member = dataclasses.replace(family.member(x, 2.0, 100.0), **quiet)
    assert member.noise_scale == pytest.approx((1.0, 1.1, 1.0, 1.0, 1.0))
    m = llr_moments(member, RecordModel(speed_kmh=100.0, **quiet), 100.0, 10.0, CORNER_POINTS)
    assert m.kl_01 == pytest.approx(1000 / 2 * (1.1 - 1 - math.log(1.1)), rel=1e-6)
