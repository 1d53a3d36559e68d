"""A sensor's static offset (bias) does not move the Kalman bank's statistic."""

import dataclasses

import numpy as np
import pytest

import damperwatch.detectors.kalman as kalman
from damperwatch.simulators import DamperState, TrackSettings, simulate


@pytest.fixture(scope="module")
def records():
    track = TrackSettings(length=800.0, synthesis="gaussian", cross_level_sigma=0.5e-3)
    return [simulate(100.0, DamperState(d), track=track, seed=31) for d in ({}, {"12": 0.4})]


def test_a_static_offset_per_channel_changes_nothing(records, monkeypatch):
    det = kalman.KalmanDetector().fit(None)
    offsets = np.array([[0.3], [-0.2], [0.1], [0.4], [-0.35]])  # m/s^2, per channel
    biased = [dataclasses.replace(r, accelerations=r.accelerations + offsets[:len(r.channels)])
              for r in records]
    plain = det.decision_statistic(records)
    np.testing.assert_allclose(det.decision_statistic(biased), plain, atol=1e-9)
    assert [d.damper for d in det.detect(biased)] == ["none", "12"]
    # Kept in, the offsets read as a misfit of every hypothesis (the test can fail).
    monkeypatch.setattr(kalman, "REMOVE_OFFSET", False)
    assert np.max(np.abs(det.decision_statistic(biased) - plain)) > 0.05
