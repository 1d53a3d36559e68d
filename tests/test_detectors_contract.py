"""One contract, run over every registered detector (rms, kalman, classifier).

A detector whose module does not exist yet is skipped, with the reason.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from sklearn.base import clone

from damperwatch.datasets.generate import record_for
from damperwatch.datasets.spec import DatasetSpec
from damperwatch.detectors.base import LABELS, DamperDetector, Detection
from damperwatch.detectors.registry import DETECTORS, detector_class, make_detector
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.simulators import DamperState, TrackSettings, simulate

#: Small training set: healthy and each damper at 0 and 0.3 of c_b, Gaussian track
#: with cross-level, tolerances and noise, three speeds, 1 km records.
TRAIN = DatasetSpec(levels=(0.0, 0.3), speeds=(100.0, 130.0, 160.0), synthesis=("gaussian",),
                    cross_level=(0.4e-3,), damper_tolerance=0.03, spring_tolerance=0.03,
                    noise_abs=0.01, healthy_repeats=2, realisations=3, length=1000.0, seed=11)


def _available(name: str) -> bool:
    module = DETECTORS[name].partition(":")[0]
    return importlib.util.find_spec(module) is not None


DETECTOR_NAMES = [
    pytest.param(name, marks=pytest.mark.skipif(
        not _available(name), reason=f"module of detector {name!r} does not exist yet"))
    for name in DETECTORS
]


@pytest.fixture(scope="module")
def train():
    records = [record_for(TRAIN, i) for i in range(TRAIN.n_records)]
    return records, [r.metadata["labels"]["failed"] for r in records]


@pytest.fixture(scope="module")
def pair():
    """The same track run by a healthy bogie and by one with damper 22 lost (0 c_b)."""
    track = TrackSettings(length=1000.0, synthesis="gaussian", cross_level_sigma=0.4e-3)
    healthy = simulate(120.0, DamperState(), track=track, seed=5)
    failed = simulate(120.0, DamperState({"22": 0.0}), track=track, seed=5)
    return healthy, failed


@pytest.fixture(scope="module")
def fitted(train):
    records, labels = train
    cache = {}

    def get(name):
        if name not in cache:
            det = make_detector(name)
            assert det.fit(records, labels) is det
            cache[name] = det
        return cache[name]

    return get


@pytest.mark.parametrize("name", DETECTOR_NAMES)
def test_is_a_detector_with_sklearn_parameters(name):
    cls = detector_class(name)
    det = cls()
    assert isinstance(det, DamperDetector)
    assert det.name == name
    params = det.get_params()
    assert "threshold" in params and "points" in params
    twin = clone(det)
    assert twin is not det
    assert twin.get_params().keys() == params.keys()
    assert repr(twin.get_params()) == repr(params)
    assert det.set_params(threshold=0.6) is det and det.threshold == 0.6
    with pytest.raises(TypeError):
        cls(no_such_parameter=1)


@pytest.mark.parametrize("name", DETECTOR_NAMES)
def test_fit_returns_self_and_clone_is_unfitted(name, fitted):
    det = fitted(name)
    learned = [k for k in vars(det) if k.endswith("_") and not k.startswith("_")]
    assert learned, "a fitted detector has learned attributes ending in _"
    twin = clone(det)
    assert not any(k.endswith("_") and not k.startswith("_") for k in vars(twin))


@pytest.mark.parametrize("name", DETECTOR_NAMES)
def test_scores_predictions_and_detections(name, fitted, pair):
    det = fitted(name)
    records = list(pair)
    scores = det.class_scores(records)
    assert scores.shape == (2, len(LABELS))
    assert np.all(scores >= 0)
    np.testing.assert_allclose(scores.sum(axis=1), 1.0, atol=1e-9)
    pred = det.predict(records)
    assert pred.shape == (2,) and set(pred) <= set(LABELS)
    np.testing.assert_allclose(det.fault_score(records), 1 - scores[:, 0])
    detections = det.detect(records)
    assert all(isinstance(d, Detection) and d.detector == name for d in detections)
    for d, s in zip(detections, scores):
        assert d.damper in LABELS
        assert 0.0 <= d.remaining_fraction <= 1.0
        if d.damper == "none":
            assert d.remaining_fraction == 1.0
        assert set(d.scores) == set(LABELS)
        assert d.fault_score == pytest.approx(1 - s[0])
    remaining = det.remaining_fraction(records, ["none", "22"])
    assert remaining.shape == (2,) and remaining[0] == 1.0


@pytest.mark.parametrize("name", DETECTOR_NAMES)
def test_fault_score_higher_for_a_failed_damper(name, fitted, pair):
    healthy, failed = pair
    score = fitted(name).fault_score([healthy, failed])
    assert score[1] > score[0]


@pytest.mark.parametrize("name", DETECTOR_NAMES)
def test_fully_failed_damper_is_found(name, fitted, pair):
    _, failed = pair
    det = fitted(name)
    assert det.predict([failed])[0] == "22"
    assert det.remaining_fraction([failed], ["22"])[0] < 0.3


@pytest.mark.parametrize("name", DETECTOR_NAMES)
def test_missing_point_is_named(name, fitted, pair):
    det = fitted(name)
    needed = tuple(det.points_)
    record = pair[0].select([p for p in ("B", "B11", "B12", "B21", "B22") if p not in needed]
                            or ["B"])
    with pytest.raises(InputDataError) as info:
        det.class_scores([record])
    assert any(p in str(info.value) for p in needed)


@pytest.mark.parametrize("name", DETECTOR_NAMES)
def test_record_without_speed_is_refused(name, fitted, pair):
    rec = pair[0]
    no_speed = type(rec)(rec.accelerations, rec.fs, rec.channels, None, rec.analysis_start)
    with pytest.raises(InputDataError, match="speed"):
        fitted(name).class_scores([no_speed])


@pytest.mark.parametrize("name", DETECTOR_NAMES)
def test_bad_threshold_is_refused(name, fitted, pair):
    det = clone(fitted(name)).set_params(threshold=1.5)
    with pytest.raises(ParameterError, match="threshold"):
        det.fit(*_fit_args(name, pair)).predict(list(pair))


def _fit_args(name, pair):
    # The classifier needs healthy and failed records; the model-based detectors none.
    records = [pair[0]] * 3 + [pair[1]]
    return records, ["none", "none", "none", "22"]
