"""Per-run evidence from the detectors' public outputs, on simulated runs of one vehicle."""

import numpy as np
import pytest

from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.rms import RMSDetector
from damperwatch.monitoring.evidence import DAMPERS, detector_llr, run_evidence
from damperwatch.monitoring.simulated import simulated_vehicle, vehicle_run


@pytest.fixture(scope="module")
def runs():
    vehicle = simulated_vehicle(3)
    # One speed, so the bank's models are built once.
    return [vehicle_run(vehicle, 10, speeds=(120.0, 120.0)),
            vehicle_run(vehicle, 11, "21", 0.8, speeds=(120.0, 120.0))]


def test_kalman_llr_matches_its_class_scores(runs):
    """The class scores are a softmax of each class's best profiled log-likelihood per
    sample at ``temperature``, with a per-record threshold added to "none": so between two
    dampers ``T log(score_a / score_b) = (llr_a - llr_b) / n``, with ``n`` the record's
    number of innovations, the same for every pair of dampers."""
    det = KalmanDetector().fit(None)
    llr = detector_llr(det, runs)
    x = det.temperature * np.log(det.class_scores(runs))[:, 1:]
    pairs = [(a, b) for a in range(4) for b in range(a + 1, 4)]
    n = np.array([[(llr[i, a] - llr[i, b]) / (x[i, a] - x[i, b]) for a, b in pairs]
                  for i in range(len(runs))])
    np.testing.assert_allclose(n, np.broadcast_to(n[:, [0]], n.shape), rtol=1e-6)
    np.testing.assert_allclose(n, np.round(n), atol=1e-3)  # a whole number of samples
    # 1 km at 120 km/h is 30 s; after the lead-in, at most 100 Hz.
    assert np.all((n > 1000) & (n <= 30 * 100))
    assert np.all(llr[0] < 0)  # healthy: every damper's loss less likely than healthy
    assert llr[1, DAMPERS.index("21")] > 0 and llr[1].argmax() == DAMPERS.index("21")


def test_run_evidence_remaining_fractions(runs):
    det = KalmanDetector().fit(None)
    ev = run_evidence(det, runs)
    assert ev[0].verdict == "none" and ev[1].verdict == "21"
    # The failed damper's estimate falls by most of the 0.2 loss, and by clearly more than
    # any other damper's estimate moves between the two runs (single-run noise).
    drop = {d: ev[0].remaining[d] - ev[1].remaining[d] for d in DAMPERS}
    assert 0.08 < drop["21"] < 0.3
    assert all(abs(drop[d]) < drop["21"] - 0.05 for d in DAMPERS if d != "21")
    assert set(ev[1].scores) == {"none", *DAMPERS}
    assert abs(sum(ev[1].scores.values()) - 1) < 1e-9


def test_rms_llr_is_its_hypothesis_log_likelihood_gap(runs):
    det = RMSDetector().fit(None)
    llr = detector_llr(det, runs)
    ll, labels = det.log_likelihood(runs), det.hypothesis_labels_
    for j, d in enumerate(DAMPERS):
        want = ll[:, labels == d].max(axis=1) - ll[:, labels == "none"].max(axis=1)
        np.testing.assert_allclose(llr[:, j], want, rtol=1e-12)


class ScoresOnly:
    """A detector that exposes class scores only (as the classifier does)."""

    def class_scores(self, records):
        return np.array([[0.5, 0.25, 0.125, 0.125, 0.0]])


def test_other_detectors_use_the_log_class_score_ratio():
    llr = detector_llr(ScoresOnly(), [None])
    np.testing.assert_allclose(llr[0, :3], np.log([0.5, 0.25, 0.25]))
    assert np.isfinite(llr).all() and llr[0, 3] < -600  # floored, not -inf


def test_sequential_test_on_simulated_runs():
    """Kalman-scored runs of one vehicle: baseline on 8 healthy runs (speed-dependent), then
    4 more healthy runs (no alarm) and damper 12 at 0.8 of its damping (alarm within 3 runs)."""
    from damperwatch.monitoring.sequential import SequentialTest

    vehicle = simulated_vehicle(4)
    speeds = (90.0, 120.0, 150.0)
    records = [vehicle_run(vehicle, 100 + i, speeds=(speeds[i % 3],) * 2) for i in range(12)]
    records += [vehicle_run(vehicle, 200 + i, "12", 0.8, speeds=(speeds[i % 3],) * 2)
                for i in range(3)]
    ev = run_evidence(KalmanDetector().fit(None), records)
    r = np.array([[e.remaining[d] for d in DAMPERS] for e in ev])
    v = np.array([rec.speed_kmh for rec in records])
    trends = SequentialTest().fit(r[:8], speed_kmh=v[:8]).run(r, start=8, speed_kmh=v)
    assert all(t.alarms == [] for k, t in enumerate(trends) if k != 1)
    assert len(trends[1].alarms) == 1 and 12 <= trends[1].alarms[0] <= 14
