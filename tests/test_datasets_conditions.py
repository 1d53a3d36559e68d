"""The hard conditions (one definition) and the spec options behind them: per-parameter
perturbation widths, track-factor choice, rails alike, logged-speed error."""

import json

import numpy as np
import pytest

from damperwatch.datasets.conditions import (
    HARD_CONDITIONS,
    WIDENED_FORMATS,
    calibration_conditions_spec,
    condition_specs,
    hard_conditions_spec,
    widened_specs,
)
from damperwatch.datasets.generate import generate, record_for
from damperwatch.datasets.labels import record_draws
from damperwatch.datasets.spec import DatasetSpec, Range
from damperwatch.datasets.store import open_dataset
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import BogieParameters

NOMINAL = BogieParameters().to_dict()


def _draws(spec, n):
    return [record_draws(spec, i)["labels"] for i in range(n)]


def test_every_parameter_is_drawn_within_its_own_width():
    spec = hard_conditions_spec(realisations=4, seed=1000)  # 100 records
    rows = _draws(spec, spec.n_records)
    for name in spec.perturbed:
        if name == "track_factor":
            continue
        dev = np.array([r[f"param_{name}"] / NOMINAL[name] - 1.0 for r in rows])
        width = spec.perturbation_width(name)
        assert np.all(np.abs(dev) <= width + 1e-12), name
        # The width is used, not a smaller one: 100 uniform draws reach past 70 % of it.
        assert np.abs(dev).max() > 0.7 * width, name
    assert spec.perturbation_width("J_w") == 0.30 and spec.perturbation_width("m_b") == 0.10
    assert spec.perturbation_width("a_b") == 0.01
    factors = {r["param_track_factor"] for r in rows}
    assert factors == {1.0, 2.0}


def test_rails_alike_in_the_share_asked_for():
    spec = hard_conditions_spec(realisations=16, seed=1001)  # 400 records
    cross = np.array([r["cross_level"] for r in _draws(spec, spec.n_records)])
    zero = np.mean(cross == 0.0)
    # Binomial(400, 0.25): standard error 2.2 %; 4.5 standard errors either side.
    assert 0.15 < zero < 0.35
    assert np.all((cross >= 0) & (cross <= 1e-3)) and cross.max() > 0.9e-3


def test_speed_error_is_applied_to_the_logged_speed_only():
    base = dict(levels=(0.2,), corners=("21",), healthy=True, speeds=Range(80.0, 150.0),
                synthesis=("gaussian",), cross_level=(0.3e-3,), length=500.0, fs=200.0,
                realisations=2, seed=1002)
    exact = DatasetSpec(**base)
    logged = DatasetSpec(**base, speed_error=0.05, speed_bias=0.02)
    for i in range(exact.n_records):
        a, b = record_for(exact, i), record_for(logged, i)
        la, lb = a.metadata["labels"], b.metadata["labels"]
        assert la["true_speed_kmh"] == lb["true_speed_kmh"] == la["speed_kmh"]
        ratio = lb["speed_kmh"] / lb["true_speed_kmh"] - 1.0
        assert 0.02 - 0.05 <= ratio <= 0.02 + 0.05 and ratio != 0.02
        assert b.speed_kmh == lb["speed_kmh"]
        # Simulated at the true speed: the same samples, and a record as long as
        # length / true speed (not the logged one).
        np.testing.assert_array_equal(a.accelerations, b.accelerations)
        v = lb["true_speed_kmh"] / 3.6
        assert b.n_samples == round(500.0 / v * 200.0) + 1


def test_new_options_leave_the_older_draws_as_they_were():
    # Stream 0 gives the speed first, as documented in labels.py: a spec written
    # before the new options existed still regenerates the same records.
    spec = DatasetSpec(speeds=Range(60.0, 160.0), parameter_perturbation=0.05, seed=7,
                       realisations=3)
    wide = DatasetSpec(speeds=Range(60.0, 160.0), parameter_perturbation=0.05, seed=7,
                       realisations=3, track_factors=(1.0, 2.0), cross_level_zero_share=0.5,
                       speed_error=0.03)
    for i in (0, 5, 40):
        expected = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(0, i, 0)))
        old, new = record_draws(spec, i)["labels"], record_draws(wide, i)["labels"]
        assert old["speed_kmh"] == expected.uniform(60.0, 160.0)
        assert new["true_speed_kmh"] == old["speed_kmh"] == old["true_speed_kmh"]
        assert new["param_m_b"] == old["param_m_b"] and new["seed"] == old["seed"]
    old_json = {k: v for k, v in spec.to_dict().items()
                if k not in ("perturbation_widths", "track_factors", "cross_level_zero_share",
                             "speed_error", "speed_bias")}
    assert DatasetSpec.from_dict(old_json) == spec


def test_json_round_trip_of_the_new_options():
    spec = hard_conditions_spec(speed_bias=-0.05, seed=3)
    back = DatasetSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert back == spec and dict(back.perturbation_widths)["J_w"] == 0.30


def test_same_seed_same_data_whatever_the_workers(tmp_path):
    spec = hard_conditions_spec(length=500.0, fs=200.0, levels=(0.4,), corners=("12",),
                                healthy_repeats=2, realisations=2, seed=1003)
    one = generate(spec, tmp_path / "one.h5", n_jobs=1, progress=False)
    two = generate(spec, tmp_path / "two.h5", n_jobs=2, progress=False, batch_size=1)
    with open_dataset(one) as a, open_dataset(two) as b:
        assert len(a) == 6
        for name in ("speed_kmh", "true_speed_kmh", "param_k_r", "cross_level", "seed"):
            np.testing.assert_array_equal(a.labels[name], b.labels[name])
        xa, _ = a.arrays()
        xb, _ = b.arrays()
        np.testing.assert_array_equal(xa, xb)


@pytest.mark.parametrize("kwargs, message", [
    ({"perturbation_widths": {"J_w": 0.3}, "perturbed": ("m_b",)}, "not in perturbed"),
    ({"perturbation_widths": {"J_w": 0.7}}, "perturbation width of J_w"),
    ({"track_factors": (0.0, 2.0)}, "track_factors"),
    ({"track_factors": (2.0, 2.0)}, "repeat"),
    ({"cross_level_zero_share": 1.5}, "cross_level_zero_share"),
    ({"speed_error": -0.01}, "speed_error"),
    ({"speed_bias": 0.8}, "speed_bias"),
])
def test_bad_new_options_are_rejected_with_a_named_message(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        DatasetSpec(**kwargs)


def test_the_set_builders_count_and_seed_their_parts():
    specs = condition_specs(7, 2, seed=1000)
    assert [s.n_records for s in specs] == [7, 40]
    assert {s.failed for s in specs[0].states} == {"none"}
    assert len({s.seed for s in specs}) == 2
    wide = widened_specs(8, 4, seed=1000)
    assert [(s.fs, s.length) for s in wide[::2]] == list(WIDENED_FORMATS)
    assert sum(s.n_records for s in wide) == 8 + 4 * 20
    seeds = {s.seed for s in wide} | {s.seed for s in widened_specs(8, 4, seed=1001)}
    assert len(seeds) == 16  # no two parts of two sets share draws
    assert calibration_conditions_spec().cross_level.low == 0.2e-3
    assert hard_conditions_spec().speed_error == HARD_CONDITIONS["speed_error"]


def test_evaluation_re_exports_the_one_definition():
    from damperwatch.detectors import evaluation

    assert evaluation.hard_conditions_spec is hard_conditions_spec
