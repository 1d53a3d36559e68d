"""A history row's evidence from one pass equals the detector's separate answers."""

import numpy as np
import pytest

from damperwatch.detectors import make_detector
from damperwatch.monitoring.evidence import DAMPERS, detector_llr, run_evidence
from damperwatch.simulators import DamperState, TrackSettings, simulate


@pytest.mark.parametrize("name", ["kalman", "rms"])
def test_one_pass_matches_detect_remaining_fraction_and_llr(name):
    track = TrackSettings(length=800.0, synthesis="gaussian", cross_level_sigma=0.3e-3)
    recs = [simulate(110.0, DamperState({"21": 0.5}), track=track, fs=200.0, seed=3),
            simulate(130.0, track=track, fs=200.0, seed=4)]
    det = make_detector(name).fit(None)
    rows = run_evidence(det, recs)
    verdicts = det.detect(recs)
    remaining = np.column_stack([det.remaining_fraction(recs, [d] * 2) for d in DAMPERS])
    llr = detector_llr(det, recs)
    assert [r.verdict for r in rows] == [v.damper for v in verdicts] == ["21", "none"]
    for i, row in enumerate(rows):
        assert row.fault_score == pytest.approx(verdicts[i].fault_score)
        assert [row.remaining[d] for d in DAMPERS] == pytest.approx(remaining[i])
        assert [row.llr[d] for d in DAMPERS] == pytest.approx(llr[i])
