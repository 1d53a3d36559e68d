"""RMS at two frame points: band mean squares, closed-form references, invariance, detection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn.base import clone

from damperwatch.detectors.base import LABELS
from damperwatch.detectors.rms import RMSDetector, band_mean_squares, reference_table
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators import (
    BogieParameters,
    DamperState,
    TrackSettings,
    expected_rms,
    simulate,
)

SPEED = 120.0


def _record(damper=None, seed=3, sigma=1.4e-3, synthesis="paper", length=800.0, fs=200.0):
    track = TrackSettings(length=length, sigma=sigma, synthesis=synthesis)
    return simulate(SPEED, damper, track=track, seed=seed, fs=fs)


@pytest.fixture(scope="module")
def detector():
    return RMSDetector().fit()


def test_band_mean_squares_of_sinusoids_land_in_their_bands():
    """Two tones, at 6 m and 30 m wavelength at 36 km/h (10 m/s): 1.667 Hz and 0.333 Hz."""
    fs, v = 100.0, 10.0
    t = np.arange(int(300 * fs)) / fs
    x = 0.3 * np.sin(2 * math.pi * v / 6.0 * t) + 0.1 * np.cos(2 * math.pi * v / 30.0 * t)
    rec = Record(np.vstack([x, 2 * x]), fs, ("B11", "B12"), v * 3.6)
    edges = (3.0, 5.0, 8.5, 20.0, 120.0)
    ms, duration = band_mean_squares(rec, ("B11", "B12"), edges)
    assert duration == pytest.approx(300.0)
    np.testing.assert_allclose(ms[:4], [0.0, 0.3**2 / 2, 0.0, 0.1**2 / 2], atol=1e-6)
    np.testing.assert_allclose(ms[4:], 4 * ms[:4], rtol=1e-9)


@pytest.mark.parametrize("damper", [DamperState(), DamperState({"21": 0.0})])
def test_band_references_add_up_to_the_closed_form_rms(damper):
    """Summed over the bands (3-120 m), the references equal expected_rms^2."""
    from damperwatch.detectors.hypotheses import Hypothesis

    corner = "" if damper.failed == "none" else damper.failed
    hyp = Hypothesis(damper.failed, corner, damper.damping_dict().get(corner, 1.0))
    table = reference_table(BogieParameters(), SPEED, ("B11", "B22"),
                            (3.0, 4.0, 6.5, 12.0, 120.0), (hyp,))
    rms = expected_rms(SPEED, damper, track=TrackSettings(sigma=1e-3, n_components=3000))
    total = table.vertical[0].reshape(2, -1).sum(axis=1)
    np.testing.assert_allclose(total, [rms["B11"] ** 2, rms["B22"] ** 2], rtol=5e-3)


def test_simulated_band_mean_squares_match_the_references(detector):
    """Time-domain simulation (paper synthesis) against the closed-form references."""
    rec = simulate(SPEED, DamperState({"12": 0.2}), seed=4, fs=200.0)
    ms, _ = band_mean_squares(rec, detector.points_, detector.band_edges_)
    ref = detector.references(SPEED)
    h = int(np.flatnonzero((detector.hypothesis_labels_ == "12")
                           & np.isclose(detector.hypothesis_levels_, 0.2))[0])
    expected = 1.4**2 * ref.vertical[h]
    np.testing.assert_allclose(ms, expected, rtol=0.15)
    assert abs(np.mean(np.log(ms / expected))) < 0.03


def test_verdict_is_invariant_to_the_track_sigma(detector):
    """Same seed at 1.0 and 2.0 mm: the record scales by 2, the scores must not move."""
    a, b = (_record(DamperState({"22": 0.3}), seed=7, sigma=s) for s in (1.0e-3, 2.0e-3))
    np.testing.assert_allclose(b.accelerations, 2 * a.accelerations, rtol=1e-9, atol=1e-12)
    sa, sb = detector.class_scores([a, b])
    np.testing.assert_allclose(sa, sb, atol=1e-6)
    assert detector.predict([a])[0] == detector.predict([b])[0] == "22"


def test_healthy_record_is_none(detector):
    rec = _record(seed=11)
    det = detector.detect([rec])[0]
    assert det.damper == "none" and det.remaining_fraction == 1.0
    assert det.fault_score < 0.5
    assert sum(det.scores.values()) == pytest.approx(1.0)


@pytest.mark.parametrize("corner", ["11", "12", "21", "22"])
def test_fully_failed_damper_is_found_with_its_severity(detector, corner):
    rec = _record(DamperState({corner: 0.0}), seed=30 + int(corner))
    scores = detector.class_scores([rec])
    assert scores.shape == (1, len(LABELS))
    label = detector.predict([rec])
    assert label[0] == corner
    assert detector.remaining_fraction([rec], label)[0] < 0.15


def test_broadband_rms_alone_cannot_tell_the_dampers_apart():
    """One band: after fitting out sigma only the B11/B12 ratio is left, and 11 at 0.5
    gives the ratio of 22 at a lower level."""
    det = RMSDetector(band_edges=(3.0, 120.0)).fit()
    rec = _record(DamperState({"11": 0.5}), seed=2)
    ms, duration = band_mean_squares(rec, det.points_, det.band_edges_)
    _, chi2 = det._fit_hypotheses(ms, duration, SPEED)
    # Some hypothesis of another damper fits the two RMS values as well as the truth ...
    assert chi2[det.hypothesis_labels_ != "11"].min() < 0.5
    # ... while with wavelength bands none comes close.
    banded = RMSDetector().fit()
    ms, duration = band_mean_squares(rec, banded.points_, banded.band_edges_)
    _, chi2 = banded._fit_hypotheses(ms, duration, SPEED)
    assert chi2[banded.hypothesis_labels_ != "11"].min() > 3


def test_calibration_on_healthy_records():
    recs = [_record(seed=s, synthesis="gaussian", length=700.0) for s in range(4)]
    det = RMSDetector().fit([*recs, _record(DamperState({"11": 0.0}))],
                            y=["none"] * 4 + ["11"])
    assert det.n_training_records_ == 4
    assert det.log_correction_.shape == (len(det.points_) * (det.band_edges_.size - 1),)
    # Model-consistent records: the learned correction stays small.
    assert np.all(np.abs(det.log_correction_) < 0.3)
    assert 0.25 <= det.scatter_scale_ < 5
    with pytest.raises(InputDataError, match="at least 3"):
        RMSDetector().fit(recs[:2])


def test_missing_point_is_named(detector):
    rec = _record().select(["B", "B11", "B21"])
    with pytest.raises(InputDataError, match="B12"):
        detector.predict([rec])


def test_any_pair_of_points_can_be_chosen():
    rec = _record(DamperState({"21": 0.0}), seed=9).select(["B21", "B22"])
    det = RMSDetector(points=("B21", "B22")).fit()
    assert det.predict([rec])[0] == "21"


def test_init_stores_only_and_fit_validates():
    det = RMSDetector(points=("B11", "X"), band_edges=(5.0, 3.0), tolerance=-1)
    assert det.points == ("B11", "X") and det.band_edges == (5.0, 3.0)
    with pytest.raises(ParameterError):
        det.fit()
    with pytest.raises(ParameterError, match="band_edges"):
        RMSDetector(band_edges=(5.0, 3.0)).fit()
    with pytest.raises(ParameterError, match="prior_none"):
        RMSDetector(prior_none=1.0).fit()


def test_clone_and_params_round_trip():
    det = RMSDetector(points=("B12", "B21"), threshold=0.8, levels=(0.0, 0.5))
    params = det.get_params()
    twin = clone(det)
    assert twin.get_params() == params
    twin.set_params(threshold=0.6)
    assert twin.threshold == 0.6 and det.threshold == 0.8
    assert not hasattr(twin, "points_")
    assert twin.fit() is twin and twin.points_ == ("B12", "B21")
    assert twin.hypothesis_labels_.size == 1 + 4 * 2


def test_mismatch_sensitivities_add_up_to_the_closed_form_rms():
    """The per-band log sensitivities (one-sided steps of 2 %), turned back into mean
    squares and summed over the bands, give the step of expected_rms^2 (an independent
    closed form over the whole band), for B11."""
    from damperwatch.detectors.hypotheses import Hypothesis
    from damperwatch.detectors.rms import MISMATCH_PARAMETERS

    edges = (3.0, 5.0, 8.5, 20.0, 120.0)
    p0 = BogieParameters()
    table = reference_table(p0, SPEED, ("B11",), edges, (Hypothesis("none", "", 1.0),))
    track = TrackSettings(sigma=1e-3, n_components=3000)
    base = expected_rms(SPEED, DamperState(), p0, track)["B11"] ** 2
    for name in ("m_b", "J_btheta", "k_H"):
        j = 8 + MISMATCH_PARAMETERS.index(name)
        predicted = table.vertical[0] @ np.expm1(0.02 * table.jacobian[:, j]) / 0.02
        up = expected_rms(SPEED, DamperState(), p0.with_changes(**{name: getattr(p0, name)
                                                                   * 1.02}), track)
        measured = (up["B11"] ** 2 - base) / 0.02
        assert predicted == pytest.approx(measured, rel=0.01, abs=1e-4 * base)


def test_margin_shifts_the_fault_log_odds_and_is_learned_from_healthy_records():
    recs = [_record(seed=s, synthesis="gaussian", length=700.0) for s in (40, 41, 42, 43)]
    plain = RMSDetector(margin=0.0).fit()
    odds0 = plain._fault_log_odds(plain.log_likelihood(recs))
    shifted = RMSDetector(margin=1.5).fit()
    np.testing.assert_allclose(shifted._fault_log_odds(shifted.log_likelihood(recs)),
                               odds0 - 1.5, atol=1e-9)
    det = RMSDetector(calibrate="margin").fit(recs)
    assert det.margin_ == pytest.approx(odds0.max())  # 4 records: the 99 % point is the largest
    np.testing.assert_array_equal(det.log_correction_, 0.0)
    assert det.scatter_scale_ == 1.0
    # At the learned margin no training record is a false alarm, the largest sits at 0.5.
    assert np.all(det.fault_score(recs) <= 0.5 + 1e-9)
    assert det.fault_score(recs).max() == pytest.approx(0.5)
    with pytest.raises(ParameterError, match="calibrate"):
        RMSDetector(calibrate="all").fit()
    with pytest.raises(ParameterError, match="false_alarm_rate"):
        RMSDetector(false_alarm_rate=1.0).fit()


def test_detect_scores_each_record_once(detector, monkeypatch):
    calls = []
    ll = RMSDetector.log_likelihood

    def counted(self, records):
        calls.append(len(records))
        return ll(self, records)

    monkeypatch.setattr(RMSDetector, "log_likelihood", counted)
    verdicts = detector.detect([_record(), _record(DamperState({"11": 0.0}), seed=4)])
    assert calls == [2]
    assert [v.damper for v in verdicts] == ["none", "11"]


def test_stacked_nnls_equals_scipy_nnls():
    """The 3-column non-negative least squares of the fit, all problems at once, against
    scipy's active-set NNLS one problem at a time (independent algorithm): random
    problems, ones with an all-zero optimum, and the dependent columns of a zero
    cross-level bound (two equal columns), where only the fitted model is unique."""
    from scipy.optimize import nnls

    from damperwatch.detectors.rms import _nnls3

    rng = np.random.default_rng(11)
    A = rng.standard_normal((200, 12, 3))
    b = rng.standard_normal((200, 12))
    b[:20] = -np.einsum("nmk,k->nm", np.abs(A[:20]), np.ones(3))  # optimum 0 for many
    A[20:40, :, 1] = A[20:40, :, 0]  # dependent columns
    got = _nnls3(A, b)
    assert np.all(got >= 0)
    for a, y, x in zip(A, b, got):
        ref, _ = nnls(a, y)
        np.testing.assert_allclose(a @ x, a @ ref, atol=1e-9 * (1 + np.abs(y).max()))
        assert np.linalg.norm(a @ x - y) <= np.linalg.norm(a @ ref - y) + 1e-9
    independent = np.r_[0:20, 40:200]
    np.testing.assert_allclose(got[independent],
                               [nnls(A[i], b[i])[0] for i in independent], atol=1e-9)
