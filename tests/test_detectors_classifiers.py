"""Features, the classifier detector, its array estimators and the grouped cross-validation."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import LEARNING
from sklearn.utils.estimator_checks import parametrize_with_checks
from threadpoolctl import threadpool_limits

from damperwatch.datasets.generate import generate, record_for
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.datasets.store import open_dataset
from damperwatch.detectors.classifiers import (
    ClassifierDetector,
    DamperBlocks,
    DamperClassifier,
    RealisationSpeedSplit,
    SeverityRegressor,
    SpeedInteractions,
    cross_validate_models,
)
from damperwatch.detectors.features import CORNER_POINTS, RecordFeatures, resolve_groups
from damperwatch.exceptions import InputDataError, ParameterError, SamplingRateError
from damperwatch.records import Record
from damperwatch.simulators import DamperState, TrackSettings, simulate

# The small training sets here hold fewer healthy records than a 1 % rate needs (tested
# once, in test_threshold_is_calibrated_on_out_of_fold_healthy_scores).
pytestmark = pytest.mark.filterwarnings("ignore:the decision threshold is set on")

SPEC = dict(LEARNING, spring_tolerance=0.03, noise_abs=0.01)
#: Training set: 3 speeds x (2 healthy + 8 failed states) x 3 realisations.
TRAIN = DatasetSpec(speeds=(100.0, 130.0, 160.0), healthy_repeats=2, realisations=3, seed=21,
                    **SPEC)
#: Held-out set: other seed, speeds between the training ones.
TEST = DatasetSpec(speeds=(115.0, 145.0), healthy_repeats=1, realisations=1, seed=22, **SPEC)


@pytest.fixture(scope="module")
def train():
    return [record_for(TRAIN, i) for i in range(TRAIN.n_records)]


@pytest.fixture(scope="module")
def test_records():
    return [record_for(TEST, i) for i in range(TEST.n_records)]


@pytest.fixture(scope="module")
def detector(train):
    return ClassifierDetector().fit(train)


# The array estimators pass scikit-learn's checks -----------------------------------------

@parametrize_with_checks([DamperClassifier("logistic"), DamperClassifier("hgb"),
                          DamperClassifier("forest"), SeverityRegressor(n_groups=1),
                          SpeedInteractions(), DamperBlocks(n_groups=1)])
def test_sklearn_estimator_checks(estimator, check):
    # One thread: the OpenMP pool of gradient boosting only slows these tiny fits down.
    with threadpool_limits(1):
        check(estimator)


# Features ---------------------------------------------------------------------------------

def _synthetic(channels: dict[str, np.ndarray], fs=200.0, speed=120.0) -> Record:
    names = tuple(channels)
    return Record(np.vstack([channels[n] for n in names]), fs, names, speed)


def _noise(n, seed, fs=200.0):
    """Band-limited (1-15 Hz) Gaussian noise, shape (n,)."""
    import scipy.signal

    rng = np.random.default_rng(seed)
    b, a = scipy.signal.butter(4, [1.0, 15.0], btype="band", fs=fs)
    return scipy.signal.lfilter(b, a, rng.standard_normal(n))


def test_features_are_scale_invariant_by_default(train):
    """The system is linear: every acceleration scales with the unknown track sigma, and
    the default features do not."""
    rec = train[5]
    scaled = Record(rec.accelerations * 1.7, rec.fs, rec.channels, rec.speed_kmh,
                    rec.analysis_start)
    features = RecordFeatures().fit()
    np.testing.assert_allclose(features.transform([scaled]), features.transform([rec]),
                               rtol=1e-9, atol=1e-12)
    with_level = RecordFeatures(groups=("rms_ratio", "level")).fit()
    diff = with_level.transform([scaled]) - with_level.transform([rec])
    names = list(with_level.get_feature_names_out())
    level = [i for i, n in enumerate(names) if n.startswith("log10_rms")]
    np.testing.assert_allclose(diff[0, level], np.log10(1.7), rtol=1e-9)


def test_cross_correlation_peaks_at_the_wheelbase_delay():
    """A rear point that repeats the front one ``tau = 2 a_b / V`` later correlates fully
    at lag +tau (the paper's ref. 8 convention: front leads)."""
    fs, speed = 200.0, 90.0
    tau = 2.5 / (speed / 3.6)  # 0.1 s = 20 samples
    shift = round(tau * fs)
    x = _noise(12000 + shift, 1, fs)
    rec = _synthetic({"B11": x[shift:], "B21": x[:-shift]}, fs, speed)
    f = RecordFeatures(points=("B11", "B21"), groups=("xcorr",)).fit()
    minus, zero, plus = f.transform([rec])[0]
    assert plus == pytest.approx(1.0, abs=0.02)
    assert abs(zero) < 0.9 and plus > max(minus, zero)


def test_band_features_partition_the_variance():
    rec = _synthetic({"B11": _noise(8000, 2), "B12": _noise(8000, 3)})
    f = RecordFeatures(points=("B11", "B12"), groups=("band",)).fit()
    row = f.transform([rec])[0].reshape(2, -1)
    # log(band RMS / RMS): the band variances add up to the total.
    np.testing.assert_allclose(np.exp(2 * row).sum(axis=1), 1.0, rtol=1e-9)


def test_modal_coherency_of_a_pure_roll_bounce_coupling():
    """Corners built from bounce b and roll r = b: roll-bounce coherency 1 + 0j."""
    b, p = _noise(8000, 4), _noise(8000, 5)
    r = b.copy()
    corners = {"B11": b + p - r, "B12": b + p + r, "B21": b - p - r, "B22": b - p + r}
    f = RecordFeatures(groups=("modal",)).fit()
    names = list(f.get_feature_names_out())
    row = f.transform([_synthetic(corners)])[0]
    assert row[names.index("modal_coherency_re[roll-bounce,all]")] == pytest.approx(1, abs=1e-9)
    assert row[names.index("modal_coherency_im[roll-bounce,all]")] == pytest.approx(0, abs=1e-9)
    assert abs(row[names.index("modal_coherency_re[pitch-bounce,all]")]) < 0.1
    assert row[names.index("modal_ratio[roll/bounce]")] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("corner", ["11", "12", "21", "22"])
def test_modal_coupling_signs_name_the_corner(corner):
    """A lost damper raises the motion at its corner: roll (side 2 up) couples with bounce
    with the sign of the side, with pitch (front up) with the sign of wheelbase x side."""
    track = TrackSettings(length=1500.0)
    rec = simulate(140.0, DamperState({corner: 0.0}), track=track, seed=3)
    f = RecordFeatures(groups=("modal",)).fit()
    names = list(f.get_feature_names_out())
    row = f.transform([rec])[0]
    side = -1 if corner[1] == "1" else 1
    front = 1 if corner[0] == "1" else -1
    assert np.sign(row[names.index("modal_coherency_re[roll-bounce,all]")]) == side
    assert np.sign(row[names.index("modal_coherency_re[roll-pitch,all]")]) == side * front


def test_feature_errors_name_the_problem(train):
    rec = train[0]
    with pytest.raises(InputDataError, match="B21"):
        RecordFeatures().fit().transform([rec, rec.select(["B", "B11", "B12", "B22"])])
    with pytest.raises(InputDataError, match="record 1"):
        RecordFeatures().fit().transform([rec, rec.select(["B11"])])
    with pytest.raises(ParameterError, match="four corner points"):
        resolve_groups(("modal",), ("B11", "B12"))
    with pytest.raises(ParameterError, match="unknown feature group"):
        RecordFeatures(groups=("nope",)).fit()
    with pytest.raises(ParameterError, match="unknown point"):
        RecordFeatures(points=("B33",)).fit()
    with pytest.raises(ParameterError, match="contiguous"):
        RecordFeatures(bands=((1.0, 2.0), (3.0, 4.0))).fit()
    low = Record(rec.accelerations[:, ::20], rec.fs / 20, rec.channels, rec.speed_kmh)
    with pytest.raises(SamplingRateError, match="25 Hz"):
        RecordFeatures().fit().transform([low])
    short = Record(rec.accelerations[:, :1500], rec.fs, rec.channels, rec.speed_kmh)
    with pytest.raises(InputDataError, match="too short"):
        RecordFeatures().fit().transform([short])


def test_feature_names_and_auto_groups(train):
    four = RecordFeatures().fit()
    assert "modal" in four.groups_ and "coherency" not in four.groups_
    two = RecordFeatures(points="B21,B22").fit()
    assert "coherency" in two.groups_ and "modal" not in two.groups_
    for f in (four, two):
        X = f.transform(train[:2])
        assert X.shape == (2, len(f.get_feature_names_out())) and np.all(np.isfinite(X))
        assert f.get_feature_names_out()[f.speed_column_] == "speed_kmh"
        np.testing.assert_array_equal(X[:, f.speed_column_], [r.speed_kmh for r in train[:2]])


# The classifier detector ------------------------------------------------------------------

def test_finds_each_fully_failed_damper(detector, test_records):
    """On held-out tracks and speeds, every damper at 0 c_b is named, and its severity is
    estimated within 0.2 of c_b."""
    lost = [r for r in test_records if r.metadata["labels"]["level"] == 0.0]
    assert {r.metadata["labels"]["failed"] for r in lost} == set(CORNER_POINTS_LABELS)
    truth = [r.metadata["labels"]["failed"] for r in lost]
    np.testing.assert_array_equal(detector.predict(lost), truth)
    assert np.all(detector.remaining_fraction(lost, truth) < 0.2)


CORNER_POINTS_LABELS = tuple(p[1:] for p in CORNER_POINTS)


def test_healthy_held_out_records_are_not_flagged(detector, test_records):
    healthy = [r for r in test_records if r.metadata["labels"]["failed"] == "none"]
    assert list(detector.predict(healthy)) == ["none"] * len(healthy)


def test_threshold_is_calibrated_on_out_of_fold_healthy_scores(train, detector):
    """The decision threshold sits above the healthy training records' fault scores from
    models that never saw their track; the decision uses it; a stricter target never
    lowers it; without a target the fixed threshold is kept."""
    n_healthy = sum(r.metadata["labels"]["failed"] == "none" for r in train)
    assert detector.healthy_oof_scores_.shape == (n_healthy,)
    assert detector.threshold_ >= detector.threshold
    assert np.all(detector.healthy_oof_scores_ < detector.threshold_)  # 18 records: the max
    scores = detector.class_scores(train)
    expected = np.where(1.0 - scores[:, 0] >= detector.threshold_,
                        np.array(["11", "12", "21", "22"])[np.argmax(scores[:, 1:], axis=1)],
                        "none")
    np.testing.assert_array_equal(detector.predict(train), expected)
    with pytest.warns(UserWarning, match=f"set on {n_healthy} healthy record.*at least 100"):
        ClassifierDetector().fit(train)
    loose = ClassifierDetector(false_alarm_rate=0.9).fit(train)
    assert loose.threshold_ <= detector.threshold_
    fixed = ClassifierDetector(false_alarm_rate=None).fit(train)
    assert fixed.threshold_ == fixed.threshold == 0.8 and fixed.healthy_oof_scores_.size == 0
    np.testing.assert_allclose(fixed.class_scores(train[:4]), scores[:4])


def test_threshold_calibration_refuses_what_it_cannot_do(train):
    with pytest.raises(ParameterError, match="false_alarm_rate"):
        ClassifierDetector(false_alarm_rate=1.5).fit(train)
    healthy = next(r for r in train if r.metadata["labels"]["failed"] == "none")
    failed = next(r for r in train if r.metadata["labels"]["failed"] != "none")
    with pytest.raises(InputDataError, match="at least 3 tracks"):
        ClassifierDetector().fit([healthy, failed])
    assert ClassifierDetector(false_alarm_rate=None).fit([healthy, failed]).threshold_ == 0.8


def test_fit_from_a_lazy_dataset_equals_fit_from_a_list(tmp_path, train):
    path = generate(TRAIN, tmp_path / "train.h5", n_jobs=1, progress=False)
    with open_dataset(path) as ds:
        lazy = ClassifierDetector().fit(ds.records())
        stored = list(ds.records(range(0, len(ds), 7)))
    listed = ClassifierDetector().fit(list(train))
    # float32 storage: the same decisions, scores within single-precision noise.
    np.testing.assert_array_equal(lazy.predict(stored), listed.predict(stored))
    np.testing.assert_allclose(lazy.class_scores(stored), listed.class_scores(stored),
                               atol=1e-3)


def test_labels_can_be_given_explicitly(train):
    y = [r.metadata["labels"] for r in train]
    plain = [Record(r.accelerations, r.fs, r.channels, r.speed_kmh, r.analysis_start)
             for r in train]
    a = ClassifierDetector().fit(plain, y)
    b = ClassifierDetector().fit(train)
    np.testing.assert_allclose(a.class_scores(train[:5]), b.class_scores(train[:5]))
    with pytest.raises(InputDataError, match="damping"):
        ClassifierDetector().fit(plain, [d["failed"] for d in y])


def test_fit_refuses_unusable_labels(train):
    healthy = [r for r in train if r.metadata["labels"]["failed"] == "none"]
    with pytest.raises(InputDataError, match="healthy and failed"):
        ClassifierDetector().fit(healthy)
    two = [dict(r.metadata["labels"], failed="11+22") for r in train[:3]]
    with pytest.raises(InputDataError, match="11\\+22"):
        ClassifierDetector().fit(train[:3], two)
    with pytest.raises(ParameterError, match="unknown classifier model"):
        ClassifierDetector(model="svm").fit(train)
    with pytest.raises(ParameterError, match="threshold"):
        ClassifierDetector(threshold=0.0).fit(train)


def test_unseen_label_in_remaining_fraction_is_refused(detector, test_records):
    with pytest.raises(InputDataError, match="unknown damper label"):
        detector.remaining_fraction(test_records[:1], ["33"])


# Cross-validation -------------------------------------------------------------------------

def test_split_holds_out_realisations_and_speeds_together():
    rng = np.random.default_rng(0)
    groups = np.column_stack([rng.integers(0, 6, 300), rng.choice([60, 80, 100, 120, 140,
                                                                   160], 300)])
    X = np.zeros((300, 1))
    folds = list(RealisationSpeedSplit(3).split(X, groups=groups))
    assert len(folds) == 3
    tested = np.zeros(300, dtype=int)
    for train, test in folds:
        assert len(train) and len(test)
        for col in (0, 1):
            assert not set(groups[train, col]) & set(groups[test, col])
        tested[test] += 1
    assert tested.max() == 1
    with pytest.raises(ParameterError, match="at least 3 speeds"):
        list(RealisationSpeedSplit(3).split(X, groups=np.column_stack([groups[:, 0],
                                                                       groups[:, 1] > 100])))


def test_cross_validation_reports_each_model(train):
    result = cross_validate_models(train, models=("logistic",), n_splits=3)
    r = result["logistic"]
    assert r["n_test"] > 0
    assert set(r) >= {"accuracy", "isolation_accuracy", "isolation_by_level",
                      "false_alarm_rate", "severity_mae"}
    # A damper at 0 c_b is unmistakable even at a speed the fold never trained on.
    assert r["isolation_by_level"]["0.0"] >= 0.9


def test_speed_outside_the_training_range_warns(detector):
    assert detector.speed_range_ == (100.0, 160.0)
    slow = simulate(70.0, DamperState(), track=TrackSettings(length=800.0), seed=1)
    with pytest.warns(UserWarning, match="outside the training range 100-160 km/h"):
        detector.class_scores([slow])
