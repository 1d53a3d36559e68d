"""Parameter validation and the documentation contract of the public simulator API."""

from __future__ import annotations

import math

import pytest

from damperwatch.exceptions import ParameterError
from damperwatch.simulators import BogieParameters, DamperState, TrackSettings, synthesise


def test_table1_defaults():
    p = BogieParameters()
    assert (p.m_b, p.m_w, p.m_r) == (2700.0, 1400.0, 175.0)
    assert (2 * p.a_b, 2 * p.b, 2 * p.e) == (2.5, 2.0, 1.5)
    assert (p.J_btheta, p.J_bphi) == (1728.0, 1323.0)
    assert (p.k_b, p.c_b, p.k_r, p.c_r, p.k_H) == (0.616e6, 9.05e3, 70e6, 60e3, 1500e6)
    assert p.track_factor == 2.0


def test_wheelset_roll_inertia_default_is_the_documented_estimate():
    """J_w = 700 kg m^2: two 350 kg wheels (disc r = 0.46 m) at +/-0.75 m, 700 kg axle 2.2 m."""
    wheels = 2 * 350.0 * (0.46**2 / 4 + 0.75**2)
    axle = 700.0 * 2.2**2 / 12
    assert BogieParameters().J_w == pytest.approx(wheels + axle, rel=0.03)


@pytest.mark.parametrize(("name", "value"), [
    ("m_b", 0.0), ("m_w", -1400.0), ("m_r", 0.0), ("J_btheta", 0.0), ("J_bphi", -1.0),
    ("J_w", 0.0), ("k_b", 0.0), ("k_r", -70e6), ("k_H", 0.0), ("a_b", 0.0), ("b", -1.0),
    ("e", 0.0), ("track_factor", 0.0), ("c_b", -1.0), ("c_r", -60e3), ("m_b", math.nan),
    ("k_b", math.inf),
])
def test_invalid_bogie_parameter_named_in_the_error(name, value):
    with pytest.raises(ParameterError) as info:
        BogieParameters(**{name: value})
    assert isinstance(info.value, ValueError)
    message = str(info.value)
    assert name in message and repr(value) in message
    # the same through with_changes
    with pytest.raises(ParameterError, match=name):
        BogieParameters().with_changes(**{name: value})


def test_zero_damping_is_allowed():
    assert BogieParameters(c_b=0.0, c_r=0.0).c_b == 0.0


def test_unknown_bogie_parameter():
    with pytest.raises(ParameterError, match="J_x"):
        BogieParameters().with_changes(J_x=1.0)
    with pytest.raises(TypeError):
        BogieParameters(J_x=1.0)


@pytest.mark.parametrize(("damping", "text"), [
    ({"11": 1.2}, "1.2"), ({"12": -0.1}, "-0.1"), ({"21": math.nan}, "nan"),
    ({"13": 0.5}, "13"), ({"B11": 0.5}, "B11"),
])
def test_invalid_damper_state(damping, text):
    with pytest.raises(ParameterError) as info:
        DamperState(damping)
    message = str(info.value)
    assert text in message
    if text not in ("13", "B11", "nan"):
        assert "[0, 1]" in message  # the valid range


def test_damper_state_range_and_labels():
    assert DamperState({"11": 0.0}).damping == (0.0, 1.0, 1.0, 1.0)
    assert DamperState({"22": 1.0, "12": 0.5}).failed == "12"
    assert DamperState().failed == "none"
    assert DamperState({"11": 1.3}, allow_above_one=True).damping[0] == 1.3
    with pytest.raises(ParameterError):
        DamperState({"11": 2.5}, allow_above_one=True)
    with pytest.raises(ParameterError, match="spring"):
        DamperState(stiffness={"21": 0.0})
    with pytest.raises(ParameterError, match="spring"):
        DamperState(stiffness={"21": -0.2})
    # eq. (45) and Table 3: one damper at 0.4 c_b -> 0.85 zeta_b
    p = BogieParameters()
    assert p.damping_ratio(DamperState({"21": 0.4})) == pytest.approx(0.85 * p.damping_ratio())


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"synthesis": "white"}, "white"), ({"length": 0.0}, "length"), ({"sigma": -1e-3}, "sigma"),
    ({"sigma": 1.4}, "metres"), ({"n_components": 1}, "n_components"),
    ({"wavelength_min": 130.0}, "wavelength_min"), ({"smoothing_length": -1.0}, "smoothing"),
    ({"cross_level_sigma": -1e-4}, "cross_level_sigma"),
])
def test_invalid_track_settings(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        TrackSettings(**kwargs)


def test_bad_quality_and_seed():
    with pytest.raises(ParameterError, match="QN3"):
        TrackSettings.for_quality("QN3")
    assert TrackSettings.for_quality("qn2").sigma == 1.7e-3
    with pytest.raises(ParameterError, match="seed"):
        synthesise(TrackSettings(), seed=-1)
