"""A margin learned from too few healthy records is not taken without a word."""

import warnings

import pytest

from damperwatch.detectors import make_detector
from damperwatch.simulators import TrackSettings, simulate


@pytest.fixture(scope="module")
def healthy():
    track = TrackSettings(length=600.0, synthesis="gaussian", cross_level_sigma=0.3e-3)
    return [simulate(120.0, track=track, fs=200.0, seed=s) for s in (1, 2)]


def test_too_few_records_for_the_target_warn_with_the_count_needed(healthy):
    with pytest.warns(UserWarning, match=r"from 2 healthy record\(s\).*at least 100"):
        make_detector("kalman", false_alarm_rate=0.01).fit(healthy)


def test_enough_records_for_a_loose_target_fit_quietly(healthy):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        det = make_detector("kalman", false_alarm_rate=0.5).fit(healthy)
    assert det.n_training_records_ == 2
