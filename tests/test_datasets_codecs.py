"""Chunk encoding: the directly called Blosc2 filter stores what HDF5's pipeline decodes."""

import sys

import h5py
import numpy as np
import pytest

from damperwatch.datasets import schema


@pytest.mark.parametrize("compression", ["blosc2-lz4", "blosc2-zstd"])
def test_the_direct_filters_chunks_decode_to_the_records_values(compression, tmp_path):
    shape = (5, 3001)
    direct = schema._direct_filter(compression, shape)
    if sys.platform.startswith("linux"):
        assert direct is not None  # the fast path is really taken where it is built
    rng = np.random.default_rng(3)
    records = [rng.standard_normal((5, n)) * 0.3 for n in (3001, 2000, 17)]
    chunks = [schema.encode_chunk(acc, shape[1], compression) for acc in records]
    # Reference: HDF5's own filter pipeline on an in-memory dataset (a B2ND frame;
    # the direct filter writes a plain Blosc2 super-chunk: other bytes).
    reference = [schema._filter_pipeline_chunk(acc, shape[1], compression) for acc in records]
    with h5py.File(tmp_path / "c.h5", "w") as f:
        dset = f.create_dataset("a", (6, *shape), dtype="<f4", chunks=(1, *shape),
                                fillvalue=np.nan, **schema.chunk_filters(compression))
        for i, chunk in enumerate(chunks + reference):
            dset.id.write_direct_chunk((i, 0, 0), chunk)
    with h5py.File(tmp_path / "c.h5", "r") as f:
        stored = f["a"][()]
    for row, acc in zip(stored, records + records):
        n = acc.shape[1]
        assert np.array_equal(row[:, :n], acc.astype(np.float32))
        assert np.isnan(row[:, n:]).all()
    assert stored[:3].tobytes() == stored[3:].tobytes()  # NaN padding included


def test_a_filter_whose_chunks_the_pipeline_decodes_otherwise_is_not_used(monkeypatch):
    monkeypatch.setattr(schema, "_DIRECT", {})
    real = schema._read_back

    def off_by_one_ulp(*args):  # as if the plugin's output decoded to other values
        values = real(*args)
        values.view(np.uint32)[0, 0] ^= 1
        return values

    monkeypatch.setattr(schema, "_read_back", off_by_one_ulp)
    assert schema._direct_filter("blosc2-lz4", (5, 100)) is None
    monkeypatch.setattr(schema, "_read_back", real)
    acc = np.ones((5, 60))
    assert schema.encode_chunk(acc, 100, "blosc2-lz4") == schema._filter_pipeline_chunk(
        acc, 100, "blosc2-lz4")


@pytest.mark.parametrize("user_value", [None, "3"])
def test_blosc2_runs_on_one_thread_unless_the_user_chose(user_value):
    """Blosc2's own threads, started anew for every chunk, cost more than they give
    (docs/datasets.md): loading the schema sets one thread, keeping a user's value."""
    import os
    import subprocess

    env = {k: v for k, v in os.environ.items() if k != "BLOSC_NTHREADS"}
    if user_value is not None:
        env["BLOSC_NTHREADS"] = user_value
    code = ("import os, numpy as np; from damperwatch.datasets import schema; "
            "schema.encode_chunk(np.zeros((5, 100)), 100, 'blosc2-lz4'); "
            "print(os.environ.get('BLOSC_NTHREADS'))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == (user_value or "1")
