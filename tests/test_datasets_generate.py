"""Generation: records agree with their labels, and with 1 or 2 workers."""

import numpy as np
import pytest

from damperwatch.datasets import DatasetSpec, generate, open_dataset, record_for
from damperwatch.datasets.labels import PARAMETER_NAMES
from damperwatch.exceptions import ParameterError, SamplingRateError
from damperwatch.simulators import BogieParameters, DamperState, steady_state, synthesise

CORNERS = ("11", "12", "21", "22")

SMALL = DatasetSpec(corners=("11", "21"), levels=(0.6, 0.0), speeds=(140.0, 160.0),
                    length=400.0, realisations=2, seed=7)
#: Every random option on, to check that the labels describe the record fully.
RICH = DatasetSpec(corners=("12", "21"), levels=(0.0,), speeds=(140.0,), length=400.0,
                   synthesis="both", cross_level=(0.0, 5e-4), damper_tolerance=0.05,
                   spring_tolerance=0.05, parameter_perturbation=0.1, realisations=1, seed=3)


@pytest.fixture(scope="module")
def small_file(tmp_path_factory):
    return generate(SMALL, tmp_path_factory.mktemp("gen") / "small.h5", n_jobs=1)


def _from_labels(labels, spec):
    """Closed-form steady state rebuilt from nothing but a record's labels."""
    track = spec.track_settings(labels["sigma"], labels["cross_level"], labels["synthesis"])
    damper = DamperState({c: labels[f"damping_{c}"] for c in CORNERS},
                         {c: labels[f"spring_{c}"] for c in CORNERS}, allow_above_one=True)
    params = BogieParameters(**{p: labels[f"param_{p}"] for p in PARAMETER_NAMES})
    return synthesise(track, labels["seed"]), damper, params


@pytest.mark.parametrize("index", range(RICH.n_records))
def test_labels_alone_reproduce_the_record_after_its_lead_in(index):
    # Independent check: the frequency-domain steady state built from the labels
    # (track seed, sigma, cross-level, damping, springs, parameters) must match
    # the time-domain record once the lead-in marked by analysis_start is over.
    record = record_for(RICH, index)
    labels = record.metadata["labels"]
    profile, damper, params = _from_labels(labels, RICH)
    start = int(np.ceil(labels["analysis_start"] * RICH.fs))
    expected = steady_state(record.time[start:], profile, labels["speed_kmh"], damper, params)
    got = record.accelerations[:, start:]
    assert np.max(np.abs(got - expected)) < 1e-3 * np.sqrt(np.mean(got**2))
    # ... and nominal parameters would not (the perturbation is really applied).
    nominal = steady_state(record.time[start:], profile, labels["speed_kmh"], damper,
                           RICH.params)
    assert np.max(np.abs(got - nominal)) > 1e-2 * np.sqrt(np.mean(got**2))


def test_stored_records_equal_their_regeneration_from_seed_and_index(small_file):
    with open_dataset(small_file) as ds:
        assert len(ds) == SMALL.n_records
        for i in range(len(ds)):
            stored = ds.record(i)
            fresh = record_for(SMALL, i)
            assert np.array_equal(stored.accelerations,
                                  fresh.accelerations.astype(np.float32).astype(np.float64))
            assert stored.metadata["labels"] == fresh.metadata["labels"]
            assert stored.analysis_start == fresh.analysis_start
            assert stored.speed_kmh == fresh.speed_kmh


def test_one_and_two_workers_give_identical_files(small_file, tmp_path):
    two = generate(SMALL, tmp_path / "two.h5", n_jobs=2, batch_size=1)
    with open_dataset(small_file) as a, open_dataset(two) as b:
        xa, la = a.arrays()
        xb, lb = b.arrays()
    assert np.array_equal(xa, xb, equal_nan=True)
    for name in la:
        assert np.array_equal(la[name], lb[name]), name


def test_record_is_independent_of_what_was_computed_before():
    first = record_for(SMALL, 13)
    for i in (0, 5, 19):
        record_for(SMALL, i)
    assert np.array_equal(record_for(SMALL, 13).accelerations, first.accelerations)


def test_sensor_noise_is_white_with_the_requested_level():
    clean_spec = DatasetSpec(corners=("22",), levels=(0.2,), length=600.0, seed=4)
    noisy_spec = DatasetSpec(corners=("22",), levels=(0.2,), length=600.0, seed=4,
                             noise_abs=0.05, noise_rel=0.1)
    clean, noisy = record_for(clean_spec, 1), record_for(noisy_spec, 1)
    noise = noisy.analysed() - clean.analysed()
    rms = np.sqrt(np.mean(clean.analysed() ** 2, axis=1))
    expected = np.sqrt(0.05**2 + (0.1 * rms) ** 2)
    np.testing.assert_allclose(noise.std(axis=1), expected, rtol=0.04)
    lag1 = np.mean(noise[:, 1:] * noise[:, :-1], axis=1) / noise.var(axis=1)
    assert np.all(np.abs(lag1) < 0.05)
    # The noise of a point does not depend on which other points are stored.
    only = DatasetSpec(corners=("22",), levels=(0.2,), length=600.0, seed=4, noise_abs=0.05,
                       noise_rel=0.1, channels=("B21",))
    assert np.array_equal(record_for(only, 1).accelerations[0], noisy.channel("B21"))


def test_channels_subset_keeps_the_requested_order():
    spec = DatasetSpec(length=400.0, channels=("B22", "B11"))
    full = record_for(DatasetSpec(length=400.0), 2)
    rec = record_for(spec, 2)
    assert rec.channels == ("B22", "B11")
    assert np.array_equal(rec.accelerations, np.vstack([full.channel("B22"),
                                                        full.channel("B11")]))


def test_infeasible_settings_fail_before_any_file_is_written(tmp_path):
    out = tmp_path / "never.h5"
    with pytest.raises(SamplingRateError, match="fs >="):
        generate(DatasetSpec(fs=50.0), out)
    with pytest.raises(ParameterError, match="too short"):
        generate(DatasetSpec(length=150.0), out)
    with pytest.raises(ParameterError, match="n_jobs"):
        generate(SMALL, out, n_jobs=0)
    assert not out.exists()
