"""Simulated vehicles under the hard conditions: one bogie fixed, each run drawn anew."""

import numpy as np

from damperwatch.datasets.conditions import HARD_CONDITIONS, hard_conditions_spec
from damperwatch.datasets.labels import record_draws
from damperwatch.monitoring.simulated import hard_run, hard_vehicle
from damperwatch.simulators import CORNERS, BogieParameters


def test_the_vehicle_is_a_draw_of_the_hard_conditions_family():
    vehicle = hard_vehicle(31)
    nominal, got = BogieParameters().to_dict(), vehicle.params.to_dict()
    for name in ("m_b", "k_b", "c_b", "J_btheta", "k_r"):
        assert abs(got[name] / nominal[name] - 1) <= HARD_CONDITIONS["parameter_perturbation"]
    assert got["track_factor"] in HARD_CONDITIONS["track_factors"]
    for c in CORNERS:
        assert abs(vehicle.damping[c] - 1) <= HARD_CONDITIONS["damper_tolerance"]
    assert hard_vehicle(31) == vehicle and hard_vehicle(32) != vehicle


def test_runs_draw_the_family_track_and_logged_speed_on_a_fixed_bogie():
    vehicle = hard_vehicle(31)
    a, b = hard_run(vehicle, 7, length=300.0, fs=200.0), hard_run(vehicle, 8, length=300.0,
                                                                   fs=200.0)
    np.testing.assert_array_equal(a.accelerations,
                                  hard_run(vehicle, 7, length=300.0, fs=200.0).accelerations)
    assert a.speed_kmh != b.speed_kmh
    for rec, seed in ((a, 7), (b, 8)):
        true = rec.metadata["true_speed_kmh"]
        assert abs(rec.speed_kmh / true - 1) <= HARD_CONDITIONS["speed_error"]
        labels = record_draws(hard_conditions_spec(healthy=True, realisations=1, seed=seed,
                                                   length=300.0, fs=200.0), 0)["labels"]
        assert true == labels["true_speed_kmh"] and rec.metadata["sigma"] == labels["sigma"]
    # A failed damper keeps `level` of its own damping, the others theirs.
    state = vehicle.state("22", 0.2)
    assert state.damping_dict()["22"] == 0.2 * vehicle.damping["22"]
    assert state.damping_dict()["11"] == vehicle.damping["11"]
    faulty = hard_run(vehicle, 7, "22", 0.2, length=300.0, fs=200.0)
    assert faulty.metadata["label"] == "22" and faulty.speed_kmh == a.speed_kmh
    assert not np.allclose(faulty.accelerations, a.accelerations)


def test_changes_take_the_vehicle_and_its_runs_beyond_the_family():
    # Over 40 vehicles, a 15 % perturbation reaches past the family's 10 % somewhere.
    beyond = [hard_vehicle(s, parameter_perturbation=0.15).params.to_dict() for s in range(40)]
    nominal = BogieParameters().to_dict()
    offsets = [abs(v["c_b"] / nominal["c_b"] - 1) for v in beyond]
    assert max(offsets) > HARD_CONDITIONS["parameter_perturbation"] and max(offsets) <= 0.15
    # A speedometer 5 % low, exactly: the logged speed is the true one times 0.95.
    vehicle = hard_vehicle(31)
    rec = hard_run(vehicle, 7, length=300.0, fs=200.0, speed_error=0.0, speed_bias=-0.05)
    assert np.isclose(rec.speed_kmh, 0.95 * rec.metadata["true_speed_kmh"])
