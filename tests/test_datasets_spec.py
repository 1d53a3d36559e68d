"""DatasetSpec: validation, the grid, JSON round trip; the per-record draws."""

import json

import numpy as np
import pytest

from damperwatch.datasets.labels import LABEL_COLUMNS, labels_for, record_draws
from damperwatch.datasets.spec import PERTURBABLE, DatasetSpec, Range
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import BogieParameters


def test_default_grid_is_the_papers_figure_9():
    spec = DatasetSpec()
    failed = [s.failed for s in spec.states]
    assert failed.count("none") == 1
    for corner in ("11", "12", "21", "22"):
        assert sorted(s.level for s in spec.states if s.failed == corner) == [0, .2, .4, .6, .8]
    assert spec.n_records == 21
    assert spec.channels == ("B", "B11", "B12", "B21", "B22")


def test_n_records_counts_every_axis_and_option():
    spec = DatasetSpec(speeds=(100.0, 140.0), sigma=("QN1", "QN2"), synthesis="both",
                       cross_level=Range(0.0, 1e-3), realisations=3, healthy_repeats=5,
                       combinations="pairs", levels=(0.5, 0.0))
    states = 5 + 4 * 2 + 6 * 2  # healthy copies, single dampers, six pairs
    assert len(spec.states) == states
    assert spec.n_records == states * 2 * 2 * 2 * 1 * 3
    assert spec.sigma == (1.4e-3, 1.7e-3)
    assert {s.failed for s in spec.states if "+" in s.failed} == {
        "11+12", "11+21", "11+22", "12+21", "12+22", "21+22"}


def test_cell_mapping_is_a_bijection_over_the_grid():
    spec = DatasetSpec(speeds=(100.0, 140.0), synthesis="both", realisations=2,
                       healthy_repeats=2, corners=("11",), levels=(0.0,))
    seen = set()
    for i in range(spec.n_records):
        c = spec.cell(i)
        seen.add((c["state"], c["speed"], c["synthesis"], c["realisation"]))
    assert len(seen) == spec.n_records
    with pytest.raises(ParameterError, match="record index"):
        spec.cell(spec.n_records)


def test_json_round_trip_is_exact():
    spec = DatasetSpec(speeds=Range(80, 160), sigma=Range(1e-3, 2e-3), cross_level=(0.0, 4e-4),
                       synthesis="both", damper_tolerance=0.05, spring_tolerance=0.02,
                       noise_abs=0.01, noise_rel=0.02, parameter_perturbation=0.1,
                       combinations=("22+11",), params=BogieParameters(c_b=8000.0),
                       channels=("B11", "B22"), paired=True, seed=12)
    back = DatasetSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert back == spec
    assert back.combinations == ("11+22",)
    assert back.params.c_b == 8000.0


@pytest.mark.parametrize("kwargs, message", [
    ({"corners": ("13",)}, "corners"),
    ({"levels": (1.0,)}, r"levels must be .* \[0, 1\)"),
    ({"levels": (-0.1,)}, "levels"),
    ({"speeds": (0.0,)}, "speeds"),
    ({"speeds": {"range": [160, 80]}}, "above high"),
    ({"sigma": (1.4,)}, "sigma"),  # mm given where m is expected
    ({"sigma": ("QN3",)}, "QN1"),
    ({"synthesis": ("fourier",)}, "synthesis"),
    ({"damper_tolerance": 0.7}, "damper_tolerance"),
    ({"realisations": 0}, "realisations"),
    ({"seed": -1}, "seed"),
    ({"channels": ("B31",)}, "channels"),
    ({"perturbed": ("mass",)}, "perturbed"),
    ({"combinations": ("11+11",)}, "two or more different dampers"),
    ({"healthy": False, "corners": ()}, "no damper state"),
    ({"length": -5.0}, "length"),
])
def test_invalid_settings_are_rejected_with_a_named_message(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        DatasetSpec(**kwargs)


def test_from_dict_rejects_unknown_keys():
    with pytest.raises(ParameterError, match="unknown dataset setting"):
        DatasetSpec.from_dict({"speed": [140.0]})


def test_differences_name_the_changed_setting():
    diff = DatasetSpec(seed=1).differences(DatasetSpec(seed=2))
    assert diff == ["seed: 1 vs 2"]


def test_seed_streams_are_the_documented_spawn_children():
    # labels.py documents SeedSequence(s, spawn_key=(0, i, k)) as the spawn tree below.
    s, i, k = 5, 7, 2
    direct = np.random.SeedSequence(s, spawn_key=(0, i, k)).generate_state(4)
    tree = np.random.SeedSequence(s).spawn(1)[0].spawn(i + 1)[i].spawn(k + 1)[k]
    assert np.array_equal(direct, tree.generate_state(4))


def test_tolerances_are_uniform_within_bounds_and_spare_the_degraded_damper():
    spec = DatasetSpec(damper_tolerance=0.05, spring_tolerance=0.1, realisations=6)
    healthy, springs = [], []
    for i in range(spec.n_records):
        lab = record_draws(spec, i)["labels"]
        for c in ("11", "12", "21", "22"):
            springs.append(lab[f"spring_{c}"])
            if c in lab["failed"].split("+"):
                assert lab[f"damping_{c}"] == lab["level"]
            else:
                healthy.append(lab[f"damping_{c}"])
    healthy, springs = np.array(healthy), np.array(springs)
    assert healthy.min() >= 0.95 and healthy.max() <= 1.05
    assert springs.min() >= 0.9 and springs.max() <= 1.1
    # ~480 uniform draws fill the interval: both ends are reached within 2.5e-3
    # (missed with probability exp(-12)).
    assert healthy.min() < 0.9525 and healthy.max() > 1.0475
    assert abs(np.mean(springs) - 1.0) < 0.01


def test_ranges_and_perturbation_are_drawn_per_record_within_bounds():
    spec = DatasetSpec(speeds=Range(100, 160), sigma=Range(1e-3, 2e-3),
                       cross_level=Range(2e-4, 6e-4), parameter_perturbation=0.1,
                       corners=("11",), levels=(0.0,), realisations=20)
    labels = [record_draws(spec, i)["labels"] for i in range(spec.n_records)]
    speed = np.array([lab["speed_kmh"] for lab in labels])
    sigma = np.array([lab["sigma"] for lab in labels])
    cross = np.array([lab["cross_level"] for lab in labels])
    assert 100 <= speed.min() and speed.max() <= 160 and np.unique(speed).size == speed.size
    assert 1e-3 <= sigma.min() and sigma.max() <= 2e-3
    assert 2e-4 <= cross.min() and cross.max() <= 6e-4
    nominal = spec.params.to_dict()
    for lab in labels:
        for name, value in nominal.items():
            ratio = lab[f"param_{name}"] / value
            if name in PERTURBABLE:
                assert 0.9 <= ratio <= 1.1
            else:
                assert ratio == 1.0  # geometry and the track factor stay nominal
    assert len({lab["seed"] for lab in labels}) == len(labels)  # a new track per record


def test_paired_cells_share_track_speed_and_bogie_but_not_the_fault():
    kw = dict(speeds=Range(100, 160), damper_tolerance=0.05, spring_tolerance=0.05,
              realisations=2, corners=("21",),
              levels=(0.6, 0.0))
    paired, unpaired = DatasetSpec(paired=True, **kw), DatasetSpec(**kw)
    shape = paired.shape
    per_state = paired.n_records // shape[0]
    for spec, shared in ((paired, True), (unpaired, False)):
        for r in range(per_state):
            rows = [record_draws(spec, s * per_state + r)["labels"] for s in range(shape[0])]
            assert {row["failed"] for row in rows} == {"none", "21"}
            for key in ("seed", "speed_kmh", "damping_11", "spring_22"):
                assert (len({row[key] for row in rows}) == 1) == shared, key


def test_labels_for_has_every_column_and_the_simulators_lead_in():
    spec = DatasetSpec(length=600.0)
    lab = labels_for(spec, 7)
    assert list(lab) == list(LABEL_COLUMNS)
    assert lab["n_samples"] == round(600 / (140 / 3.6) * 500) + 1
    # The lead-in covers at least the smoothing length plus the wheelbase (eq. 44).
    assert lab["analysis_start"] > (100 + 2.5) / (140 / 3.6)
