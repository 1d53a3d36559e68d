"""Shared test fixtures: the small dataset specs the tests repeat, and files made from them.

``TINY`` is the smallest dataset that still has a failed and a healthy record
(2 records, 500 m at 120 km/h: about 0.1 s to generate); the session-scoped
``tiny_dataset`` is generated once per test run and must not be modified
(copy it first, ``tiny_copy``).
"""

from __future__ import annotations

import shutil

import pytest

from damperwatch.datasets import DatasetSpec, generate

#: Two records (damper 21 failed, healthy), one speed, 500 m: the cheapest valid file.
TINY = DatasetSpec(corners=("21",), levels=(0.0,), speeds=(120.0,), length=500.0,
                   realisations=1, healthy_repeats=1, seed=0)
#: The learning tests' conditions: healthy and each damper at 0 and 0.4 of c_b on a
#: Gaussian track with cross-level and damper tolerances, 1 km records.
LEARNING = dict(levels=(0.0, 0.4), synthesis=("gaussian",), cross_level=(0.4e-3,),
                damper_tolerance=0.03, length=1000.0)


def learning_spec(**changes) -> DatasetSpec:
    """A :data:`LEARNING` dataset spec with ``changes`` (speeds, seed, sizes, noise...)."""
    return DatasetSpec(**{**LEARNING, **changes})


#: One damper at two levels, two speeds, 400 m: the CLI tests' dataset.
SMALL = DatasetSpec(corners=("21",), levels=(0.4, 0.0), speeds=(140.0, 160.0), length=400.0,
                    realisations=1, healthy_repeats=1, seed=3)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """Path of a generated ``TINY`` dataset (read only: copy it to change it)."""
    path = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    generate(TINY, path, n_jobs=1, progress=False)
    return path


@pytest.fixture
def tiny_copy(tiny_dataset, tmp_path):
    """A private copy of ``tiny_dataset`` in the test's own folder."""
    path = tmp_path / "tiny.h5"
    shutil.copy(tiny_dataset, path)
    return path
