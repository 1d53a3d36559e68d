"""Time-domain records against the closed-form steady state, symmetry, sensitivities."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from damperwatch.exceptions import ParameterError, SamplingRateError
from damperwatch.simulators import (
    POINTS,
    BogieParameters,
    DamperState,
    TrackSettings,
    expected_rms,
    lead_in_time,
    simulate,
    steady_state,
    steady_state_rms,
    synthesise,
)

SPEED = 140.0
V = SPEED / 3.6
SHORT = TrackSettings(length=600.0)


def _relative_rms_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((a - b) ** 2, axis=1) / np.mean(b**2, axis=1))


@pytest.mark.parametrize("damper", [DamperState(), DamperState({"11": 0.0}),
                                    DamperState({"22": 0.4}, stiffness={"12": 1.1})],
                         ids=["healthy", "failed11", "degraded22-spring12"])
def test_simulation_equals_closed_form_after_lead_in(damper):
    track = TrackSettings(length=600.0, cross_level_sigma=0.8e-3)
    profile = synthesise(track, seed=5)
    record = simulate(SPEED, damper, track=profile)
    start = math.ceil(record.analysis_start * record.fs)
    reference = steady_state(record.time, profile, SPEED, damper)[:, start:]
    assert np.all(_relative_rms_difference(record.analysed(), reference) < 1e-4)
    # and it is a real comparison: during the lead-in the two differ grossly
    early = slice(0, int(1.0 * record.fs))
    lead = steady_state(record.time[early], profile, SPEED, damper)
    assert np.all(_relative_rms_difference(record.accelerations[:, early], lead) > 0.1)


def test_record_layout_and_lead_in():
    record = simulate(SPEED, track=SHORT, seed=1, fs=400.0)
    assert record.channels == POINTS
    n = round(SHORT.length / V * 400.0) + 1
    assert record.accelerations.shape == (5, n)
    assert record.fs == 400.0
    np.testing.assert_allclose(record.time[1] - record.time[0], 1 / 400.0)
    # the trailing wheelset must be past the smoothing length before statistics start
    assert record.analysis_start >= (SHORT.smoothing_length + 2 * 1.25) / V
    assert record.analysis_start == pytest.approx(lead_in_time(SPEED, track=SHORT))
    assert record.metadata["seed"] == 1 and record.metadata["failed"] == "none"


def test_sampling_rate_does_not_change_the_samples():
    """The exact discretisation: 250 Hz and 1 kHz records agree at common instants."""
    damper = DamperState({"12": 0.2})
    slow = simulate(SPEED, damper, track=SHORT, seed=3, fs=250.0)
    fast = simulate(SPEED, damper, track=SHORT, seed=3, fs=1000.0)
    start = math.ceil(slow.analysis_start * slow.fs)
    np.testing.assert_allclose(fast.accelerations[:, ::4][:, start:], slow.analysed(),
                               rtol=0, atol=1e-4 * np.abs(slow.analysed()).max())


@pytest.mark.parametrize("seed", [0, 7])
def test_long_record_rms_approaches_closed_form(seed):
    profile = synthesise(TrackSettings(length=2000.0), seed)
    record = simulate(SPEED, track=profile)
    closed = steady_state_rms(profile, SPEED)
    measured = record.rms()
    for point in POINTS:
        # finite-record cross terms of the 300 sinusoids: ~1/(V dOmega T) ~ 8 %, averaged down
        assert measured[point] == pytest.approx(closed[point], rel=0.01)
    # the paper's synthesis has fixed amplitudes: its ensemble RMS is every seed's RMS
    expected = expected_rms(SPEED)
    for point in POINTS:
        assert closed[point] == pytest.approx(expected[point], rel=1e-12)


def test_expected_rms_is_the_mean_square_over_gaussian_seeds():
    track = TrackSettings(synthesis="gaussian", cross_level_sigma=0.6e-3)
    damper = DamperState({"21": 0.3})
    ms = np.mean([[r**2 for r in steady_state_rms(synthesise(track, s), SPEED, damper).values()]
                  for s in range(200)], axis=0)
    expected = np.array(list(expected_rms(SPEED, damper, track=track).values()))
    np.testing.assert_allclose(np.sqrt(ms), expected, rtol=0.05)


# --- 3. symmetry in the time domain --------------------------------------------------------------

def test_equal_rails_equal_dampers_give_equal_sides_exactly():
    record = simulate(SPEED, DamperState({c: 0.7 for c in ("11", "12", "21", "22")}),
                      track=SHORT, seed=2)
    a = dict(zip(record.channels, record.accelerations))
    scale = np.abs(a["B11"]).max()
    assert np.abs(a["B11"] - a["B12"]).max() < 1e-9 * scale
    assert np.abs(a["B21"] - a["B22"]).max() < 1e-9 * scale


@pytest.mark.parametrize("corner", ["11", "12", "21", "22"])
def test_one_failed_damper_breaks_the_side_symmetry(corner):
    record = simulate(SPEED, DamperState({corner: 0.0}), track=SHORT, seed=2)
    rms = record.rms()
    assert abs(rms["B11"] / rms["B12"] - 1) > 0.01
    assert abs(rms["B21"] / rms["B22"] - 1) > 0.01


def test_cross_level_breaks_side_symmetry_of_a_healthy_bogie():
    record = simulate(SPEED, track=TrackSettings(length=600.0, cross_level_sigma=0.8e-3),
                      seed=2)
    a = record.analysed()
    assert np.abs(a[1] - a[2]).max() > 0.01 * np.abs(a[1]).max()


# --- sensitivities -----------------------------------------------------------------------------

def test_frame_rms_insensitive_to_wheelset_roll_inertia():
    """J_w is not in Table 1; +/-30 % of it moves the frame RMS by < 1 % (roll excited)."""
    track = TrackSettings(cross_level_sigma=1.0e-3)
    p = BogieParameters()
    for damper in (DamperState(), DamperState({"11": 0.0})):
        base = expected_rms(SPEED, damper, p, track)
        for factor in (0.7, 1.3):
            changed = expected_rms(SPEED, damper, p.with_changes(J_w=p.J_w * factor), track)
            for point in POINTS:
                assert changed[point] == pytest.approx(base[point], rel=0.01)


def test_track_factor_readings_change_frame_rms_by_about_1_5_percent():
    p = BogieParameters()
    two = expected_rms(SPEED, params=p)
    one = expected_rms(SPEED, params=p.with_changes(track_factor=1.0))
    changes = {point: one[point] / two[point] - 1 for point in POINTS}
    # MODEL-NOTES: "about 1.5 %".  Measured: 0.8 % at B, 1.3-1.5 % above the corners.
    assert 0.01 < max(changes.values()) < 0.02
    assert all(0.003 < c < 0.02 for c in changes.values())
    # the time domain sees the same difference
    profile = synthesise(TrackSettings(length=2000.0), 0)
    sim_two = simulate(SPEED, params=p, track=profile).rms()
    sim_one = simulate(SPEED, params=p.with_changes(track_factor=1.0), track=profile).rms()
    for point in POINTS:
        assert sim_one[point] / sim_two[point] - 1 == pytest.approx(changes[point], abs=0.002)


def test_failed_damper_raises_the_rms_near_it():
    """The paper's qualitative finding: the failed corner and its diagonal rise most."""
    healthy = expected_rms(SPEED)
    for corner, diagonal in (("11", "22"), ("12", "21"), ("21", "12"), ("22", "11")):
        failed = expected_rms(SPEED, DamperState({corner: 0.0}))
        rise = {pt: failed[pt] / healthy[pt] for pt in POINTS}
        assert all(r > 1.0 for r in rise.values())
        top_two = sorted(POINTS[1:], key=rise.get)[-2:]
        assert set(top_two) == {f"B{corner}", f"B{diagonal}"}


# --- bad input ---------------------------------------------------------------------------------

def test_too_low_sampling_rate_names_the_rate_needed():
    with pytest.raises(SamplingRateError) as info:
        simulate(SPEED, track=SHORT, fs=30.0)
    message = str(info.value)
    needed = float(re.search(r"fs >= ([0-9.]+) Hz", message).group(1))
    f_max = V / SHORT.wavelength_min
    assert needed >= 2 * f_max  # at least Nyquist for the 3 m wavelength
    assert "30" in message
    record = simulate(SPEED, track=SHORT, fs=needed)  # and that rate works
    assert np.isfinite(record.accelerations).all()


def test_too_short_track_is_refused_with_the_length_needed():
    with pytest.raises(ParameterError, match="length") as info:
        simulate(SPEED, track=TrackSettings(length=150.0))
    needed = float(re.search(r"at least ([0-9.]+) m", str(info.value)).group(1))
    record = simulate(SPEED, track=TrackSettings(length=needed))
    assert record.analysed().shape[1] > 0


@pytest.mark.parametrize("speed", [0.0, -10.0, float("nan"), 1e4])
def test_bad_speed(speed):
    with pytest.raises(ParameterError, match="speed"):
        simulate(speed, track=SHORT)


def test_simulate_equals_the_plain_discretised_recurrence():
    """The fast modal path against a step-by-step loop of the public discretisation."""
    from damperwatch.simulators import discretise, state_space

    damper = DamperState({"11": 0.2}, stiffness={"22": 0.95})
    profile = synthesise(TrackSettings(length=300.0, cross_level_sigma=0.5e-3), seed=9)
    fs = 500.0
    record = simulate(SPEED, damper, track=profile, fs=fs, method="recurrence")
    model = state_space(BogieParameters(), damper)
    disc = discretise(model, 1 / fs)
    u, udot = profile.wheel_inputs(record.time, V, 2 * 1.25)
    hud = udot / fs
    x = np.zeros(22)
    out = np.empty_like(record.accelerations)
    out[:, 0] = model.C @ x + model.D @ u[:, 0]
    for n in range(record.n_samples - 1):
        x = (disc.Phi @ x + disc.G0 @ u[:, n] + disc.G1 @ u[:, n + 1]
             + disc.H0 @ hud[:, n] + disc.H1 @ hud[:, n + 1])
        out[:, n + 1] = model.C @ x + model.D @ u[:, n + 1]
    np.testing.assert_allclose(record.accelerations, out, rtol=0,
                               atol=1e-8 * np.abs(out).max())


@pytest.mark.parametrize("fs", [120.0, 500.0])
def test_superposition_agrees_with_the_recurrence(fs):
    """Lead-in by recurrence, then closed form plus modal transient, against the
    recurrence over the whole record: two exact solutions, equal to the cubic hold's
    accuracy, with no jump where one hands over to the other."""
    damper = DamperState({"21": 0.3}, stiffness={"12": 1.04})
    profile = synthesise(TrackSettings(length=500.0, cross_level_sigma=0.6e-3,
                                       synthesis="gaussian"), seed=4)
    fast = simulate(SPEED, damper, track=profile, fs=fs)
    slow = simulate(SPEED, damper, track=profile, fs=fs, method="recurrence")
    scale = np.sqrt(np.mean(slow.analysed() ** 2, axis=1, keepdims=True))
    assert np.max(np.abs(fast.accelerations - slow.accelerations) / scale) < 1e-4


def test_unknown_method_is_rejected():
    with pytest.raises(ParameterError, match="method"):
        simulate(SPEED, track=SHORT, method="euler")
