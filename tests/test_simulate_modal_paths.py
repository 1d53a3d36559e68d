"""Code paths of the modal recurrence that the paper's parameters never reach."""

import numpy as np

from damperwatch.simulators import BogieParameters, DamperState, TrackSettings, simulate, synthesise
from damperwatch.simulators.simulate import steady_state
from damperwatch.simulators.state_space import state_space


def _relative_error(record, profile, damper, params):
    ss = steady_state(record.time, profile, record.speed_kmh, damper, params)
    i0 = int(np.ceil(record.analysis_start * record.fs))
    diff = record.accelerations[:, i0:] - ss[:, i0:]
    return np.max(np.abs(diff)) / np.sqrt(np.mean(ss[:, i0:] ** 2))


def test_overdamped_track_modes_follow_the_closed_form():
    # A track damping 100x Table 1 makes the rail modes overdamped (real eigenvalues).
    params = BogieParameters(c_r=6e6)
    lam = np.linalg.eigvals(state_space(params).A)
    assert np.sum(np.abs(lam.imag) < 1e-9) >= 2
    profile = synthesise(TrackSettings(length=800.0), seed=5)
    damper = DamperState({"12": 0.3})
    record = simulate(100.0, damper, params, profile, fs=400.0)
    assert _relative_error(record, profile, damper, params) < 1e-4


def test_substeps_keep_a_low_output_rate_exact():
    # At 60 Hz output and 160 km/h the model takes several exact steps per sample.
    profile = synthesise(TrackSettings(length=800.0, cross_level_sigma=4e-4), seed=2)
    damper = DamperState({"21": 0.0})
    record = simulate(160.0, damper, track=profile, fs=60.0)
    assert record.fs == 60.0
    assert _relative_error(record, profile, damper, BogieParameters()) < 1e-4
