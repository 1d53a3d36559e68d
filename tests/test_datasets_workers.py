"""Local workers: forked (Linux), loky and in-process runs write identical files."""

import multiprocessing
import sys

import h5py
import numpy as np
import pytest

from damperwatch.datasets import DatasetSpec, generate
from damperwatch.datasets.generate import _compute_batch

generate_module = sys.modules["damperwatch.datasets.generate"]  # the package exports the function

SPEC = DatasetSpec(corners=("12",), levels=(0.2,), speeds=(130.0, 160.0), length=400.0,
                   realisations=3, seed=21)

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork pool")


def _content(path):
    with h5py.File(path, "r", locking=False) as f:
        return f["accelerations"][()], f["labels"][()], f["chunk_crc32"][()]


@linux_only
def test_forked_loky_and_in_process_files_are_identical(tmp_path):
    one = _content(generate(SPEC, tmp_path / "one.h5", n_jobs=1))
    before = set(multiprocessing.active_children())  # e.g. loky's reusable workers
    forked = _content(generate(SPEC, tmp_path / "fork.h5", n_jobs=2, batch_size=1))
    assert not set(multiprocessing.active_children()) - before  # the forked pool is gone
    loky = _content(generate(SPEC, tmp_path / "loky.h5", n_jobs=2, backend="loky"))
    for other in (forked, loky):
        assert np.array_equal(one[0], other[0], equal_nan=True)
        assert np.array_equal(one[1], other[1])
        assert np.array_equal(one[2], other[2])  # the very same stored bytes


@linux_only
def test_a_chunk_too_big_for_its_slot_travels_as_bytes():
    generate_module._SLOTS = generate_module._SlotBuffer(2, 64)
    try:
        out, _ = generate_module._into_slots(_compute_batch, SPEC, [0, 1], "none", [0, 1])
        direct, _ = _compute_batch(SPEC, [0, 1], "none")
    finally:
        generate_module._SLOTS.memory.close()
        generate_module._SLOTS = None
    assert [r[1] for r in out] == [r[1] for r in direct]  # raw chunks are > 64 bytes
