"""The speed from the front-rear delay: records simulated at known speeds."""

import numpy as np
import pytest

from damperwatch.datasets.generate import record_for
from damperwatch.datasets.spec import DatasetSpec, Range
from damperwatch.detectors.speed import SpeedEstimate, estimate_speed
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record

SPEEDS = (60.0, 100.0, 160.0)


def _records(cross_level, **changes):
    spec = DatasetSpec(**{**dict(
        speeds=SPEEDS, synthesis=("gaussian",), sigma=Range(1.0e-3, 2.0e-3),
        cross_level=(cross_level,), corners=(), length=1000.0, fs=200.0, seed=1200,
        noise_abs=0.02, noise_rel=0.02), **changes})
    return [record_for(spec, i) for i in range(spec.n_records)]


@pytest.fixture(scope="module")
def exact():
    """The detector's own bogie (Table 1), rails alike: only the delay model is tested."""
    return _records(0.0)


@pytest.fixture(scope="module")
def field_like():
    """Bogie 5 % off the model, per-corner tolerances, cross-level 0.6 mm, noise."""
    return _records(0.6e-3, parameter_perturbation=0.05, damper_tolerance=0.05,
                    spring_tolerance=0.05)


def test_speed_of_the_models_own_bogie_within_its_uncertainty(exact):
    for rec in exact:
        est = estimate_speed(rec)
        assert isinstance(est, SpeedEstimate) and est.from_data and est.given_kmh is None
        error = est.speed_kmh - rec.metadata["labels"]["true_speed_kmh"]
        assert abs(error) < 0.01 * rec.speed_kmh
        assert abs(error) < 3 * est.uncertainty_kmh
        assert est.uncertainty_kmh < 0.02 * rec.speed_kmh
        assert est.peak_ratio > 3  # one clear peak, no ambiguity in 20-250 km/h


def test_speed_of_a_field_like_bogie_with_cross_level(field_like):
    for rec in field_like:
        true = rec.metadata["labels"]["true_speed_kmh"]
        est = estimate_speed(rec)
        assert abs(est.speed_kmh / true - 1) < 0.02, (true, est)
        assert abs(est.speed_kmh - true) < 3 * est.uncertainty_kmh


@pytest.mark.parametrize("off", [-0.05, 0.05])
def test_a_given_speed_5_percent_off_is_corrected(field_like, off):
    for rec in field_like:
        true = rec.metadata["labels"]["true_speed_kmh"]
        est = estimate_speed(rec, true * (1 + off))
        assert est.from_data and est.given_kmh == pytest.approx(true * (1 + off))
        assert abs(est.speed_kmh / true - 1) < 0.02
        assert abs(est.relative_difference) > 0.025  # the lead's 3 % warning would fire


def test_a_speed_outside_the_refined_window_is_not_invented(exact):
    rec = exact[1]  # 100 km/h
    est = estimate_speed(rec, 115.0)  # 15 % off: the window 107.8-122.2 km/h misses it
    assert not est.from_data and est.speed_kmh == 115.0 and "edge" in est.reason


def test_only_front_or_only_rear_points_cannot_give_the_speed(exact):
    front = exact[0].select(["B11", "B12"])
    with pytest.raises(InputDataError, match=r"no rear \(B21, B22\) point"):
        estimate_speed(front)
    with pytest.raises(InputDataError, match=r"no front \(B11, B12\) point"):
        estimate_speed(exact[0].select(["B", "B22"]))
    est = estimate_speed(front, 60.0)
    assert not est.from_data and est.speed_kmh == 60.0 and "rear" in est.reason
    # One front and one rear point are enough (the roll is then not cancelled).
    one_side = estimate_speed(exact[0].select(["B11", "B21"]))
    assert abs(one_side.speed_kmh / 60.0 - 1) < 0.03


def test_bad_input_is_named():
    rng = np.random.default_rng(0)
    short = Record(rng.standard_normal((4, 100)), 200.0, ("B11", "B12", "B21", "B22"), 100.0)
    with pytest.raises(InputDataError, match="too short"):
        estimate_speed(short)
    with pytest.raises(ParameterError, match="speed must be"):
        estimate_speed(short, -3.0)
    with pytest.raises(ParameterError, match="refine"):
        estimate_speed(short, 100.0, refine=0.7)
    with pytest.raises(ParameterError, match="search_kmh"):
        estimate_speed(short, search_kmh=(100.0, 50.0))
    with pytest.raises(ParameterError, match="Record"):
        estimate_speed(np.zeros((4, 100)))


@pytest.fixture(scope="module")
def failed():
    """One record per corner with its damper gone (Table 1 bogie, cross-level 0.6 mm)."""
    spec = DatasetSpec(speeds=(100.0,), synthesis=("gaussian",), sigma=Range(1.0e-3, 2.0e-3),
                       cross_level=(0.6e-3,), levels=(0.0,), healthy=False, length=1000.0,
                       fs=200.0, seed=1210, noise_abs=0.02, noise_rel=0.02)
    return [record_for(spec, i) for i in range(spec.n_records)]


def test_the_failed_bogies_filters_remove_the_bias_of_a_failed_damper(failed):
    naive_errors = []
    for rec in failed:
        labels = rec.metadata["labels"]
        true = labels["true_speed_kmh"]
        naive_errors.append(abs(estimate_speed(rec).speed_kmh / true - 1))
        fixed = estimate_speed(rec, dampers={labels["failed"]: 0.0})
        # The failed bogie's own filters read the delay within 1.5 % ...
        assert abs(fixed.speed_kmh / true - 1) < 0.015, (labels["failed"], fixed)
        assert abs(fixed.speed_kmh - true) < 3 * fixed.uncertainty_kmh
        assert fixed.sides_kmh is None  # no sides' spread: the filters are the bogie's
    # ... where the four-equal-corners filters are far off (docs: up to 15 %).
    assert max(naive_errors) > 0.05


def test_per_corner_filters_of_four_equal_corners_are_the_symmetric_ones(failed):
    rec = failed[0]
    plain = estimate_speed(rec)
    # Every corner at the same fraction other than 1 (so the per-corner path runs)
    # equals the symmetric filters of a bogie with that c_b.
    import dataclasses

    from damperwatch.simulators.parameters import BogieParameters

    half = estimate_speed(rec, dampers=dict.fromkeys(("11", "12", "21", "22"), 0.5))
    p = BogieParameters()
    symmetric = estimate_speed(rec, params=dataclasses.replace(p, c_b=0.5 * p.c_b))
    assert half.speed_kmh == pytest.approx(symmetric.speed_kmh, rel=1e-9)
    assert plain.speed_kmh != pytest.approx(half.speed_kmh, rel=1e-9)


def test_per_corner_filters_need_every_corner(failed):
    rec = failed[0].select(["B11", "B21"])
    # Two points cannot give the corner displacements: the equal-corner filters are used.
    assert estimate_speed(rec, dampers={"11": 0.0}).speed_kmh == estimate_speed(rec).speed_kmh


@pytest.mark.parametrize("kwargs, message", [
    ({"dampers": {"13": 0.5}}, "unknown corner"),
    ({"dampers": {"11": -0.1}}, r"dampers\['11'\]"),
    ({"springs": {"21": 0.0}}, r"springs\['21'\]"),
    ({"dampers": {"11": float("nan")}}, "fraction"),
])
def test_bad_corner_fractions_are_named(failed, kwargs, message):
    with pytest.raises(ParameterError, match=message):
        estimate_speed(failed[0], **kwargs)
