"""A record that starts with the bogie already running (a logger's CSV, no lead-in)."""

import dataclasses

import numpy as np
import pytest

import damperwatch.detectors.kalman as kalman
from damperwatch.exceptions import InputDataError
from damperwatch.records import Record
from damperwatch.simulators import DamperState, TrackSettings, simulate

TRACK = TrackSettings(length=1200.0, synthesis="gaussian", cross_level_sigma=0.3e-3)


def _pair(dampers, seed):
    """The simulated record with its lead-in, and the same samples without it."""
    rec = simulate(120.0, DamperState(dampers), track=TRACK, seed=seed)
    start = int(np.ceil(rec.analysis_start * rec.fs))
    return rec, Record(rec.accelerations[:, start:], rec.fs, rec.channels, rec.speed_kmh)


@pytest.fixture(scope="module")
def detector():
    return kalman.KalmanDetector().fit(None)


@pytest.mark.parametrize("seed", [9, 11])
def test_a_record_without_lead_in_gets_the_verdict_of_one_with_it(detector, seed,
                                                                   monkeypatch):
    rec, cut = _pair({"21": 0.4}, seed)
    assert cut.analysis_start == 0.0
    with_lead, without = detector.decision_statistic([rec, cut])
    (verdict,) = detector.detect([cut])
    assert verdict.damper == "21"
    # 2 s fewer samples scored: the statistic moves by chance only, not by ~5.
    assert abs(without - with_lead) < 1.0
    # The filters' start-up transient, scored, would have hidden the damper.
    monkeypatch.setattr(kalman, "FILTER_RUN_IN_S", 0.0)
    raw = detector.decision_statistic([cut])[0]
    assert raw < detector.margin_ < without


def test_a_healthy_record_without_lead_in_stays_healthy(detector):
    rec, cut = _pair({}, 14)
    with_lead, without = detector.decision_statistic([rec, cut])
    assert without < detector.margin_ and abs(without - with_lead) < 1.5
    assert detector.detect([cut])[0].damper == "none"


def test_a_record_shorter_than_the_run_in_is_refused(detector):
    _, cut = _pair({}, 14)
    short = dataclasses.replace(cut, accelerations=cut.accelerations[:, :int(1.5 * cut.fs)])
    with pytest.raises(InputDataError, match="start-up"):
        detector.detect([short])
