"""The HDF5 file: readable with plain h5py, filterable, resumable, never mistaken for complete."""

import json

import h5py
import numpy as np
import pytest

from damperwatch import __version__
from damperwatch.datasets import DatasetSpec, generate, open_dataset, record_for
from damperwatch.datasets.generate import _compute_batch
from damperwatch.datasets.schema import BLOSC2_FILTER_ID, COMPRESSIONS
from damperwatch.datasets.writer import DatasetWriter
from damperwatch.exceptions import DamperwatchError, InputDataError

SPEC = DatasetSpec(corners=("11", "21"), levels=(0.6, 0.0), speeds=(120.0, 160.0),
                   length=400.0, realisations=2, seed=11)


@pytest.fixture(scope="module")
def dataset_file(tmp_path_factory):
    return generate(SPEC, tmp_path_factory.mktemp("store") / "ds.h5")


def test_plain_h5py_reads_the_documented_schema(dataset_file):
    # Exactly what docs/datasets.md tells a user without damperwatch to do.
    import hdf5plugin  # noqa: F401  (registers the Blosc2 filter of the default codec)

    with h5py.File(dataset_file, "r") as f:
        assert f.attrs["format"] == "damperwatch-dataset"
        assert f.attrs["format_version"] == 1
        assert f.attrs["complete"] == 1
        assert f.attrs["damperwatch_version"] == __version__
        assert f.attrs["units"] == "m/s^2"
        assert list(f.attrs["channels"]) == ["B", "B11", "B12", "B21", "B22"]
        assert json.loads(f.attrs["spec"]) == SPEC.to_dict()
        assert json.loads(f.attrs["parameters"])["c_b"] == SPEC.params.c_b
        acc = f["accelerations"]
        assert acc.dtype == np.float32 and acc.shape == (20, 5, SPEC.max_samples)
        assert acc.chunks == (1, 5, SPEC.max_samples)
        assert acc.id.get_create_plist().get_filter(0)[0] == BLOSC2_FILTER_ID  # hdf5plugin
        labels = f["labels"][()]
        done = f["done"][()]
        assert done.dtype == np.uint8 and done.all()
        i = int(np.flatnonzero(labels["speed_kmh"] == 160.0)[0])
        n = int(labels["n_samples"][i])
        row = acc[i]
    # HDF5's own filter pipeline decodes the chunk the workers compressed.
    expected = record_for(SPEC, i).accelerations.astype(np.float32)
    assert np.array_equal(row[:, :n], expected)
    assert np.isnan(row[:, n:]).all() and n < SPEC.max_samples  # faster record: NaN padding
    assert labels["failed"][i].decode() in ("none", "11", "21")


def test_labels_table_columns_and_values(dataset_file):
    with open_dataset(dataset_file) as ds:
        lab = ds.labels
        for name in ("failed", "damping_11", "damping_12", "damping_21", "damping_22",
                     "spring_11", "spring_22", "speed_kmh", "sigma", "cross_level", "synthesis",
                     "seed", "noise_abs", "noise_rel", "realisation", "n_samples",
                     "analysis_start", "level"):
            assert lab[name].shape == (20,), name
        assert set(lab["failed"]) == {"none", "11", "21"}
        rows = lab["failed"] == "21"
        assert np.all(lab["damping_21"][rows] == lab["level"][rows])
        assert np.all(lab["damping_11"][rows] == 1.0)
        assert np.all(lab["sigma"] == 1.4e-3)
        assert ds.counts() == {"11": 8, "21": 8, "none": 4}
        assert ds.fs == 500.0 and ds.spec == SPEC


def test_select_filters(dataset_file):
    with open_dataset(dataset_file) as ds:
        lab = ds.labels
        idx = ds.select(speed_kmh=160, failed="21")
        assert idx.size == 4
        assert np.all(lab["speed_kmh"][idx] == 160) and np.all(lab["failed"][idx] == "21")
        assert np.array_equal(ds.select(level=(0.0, 0.6)),
                              np.flatnonzero(lab["level"] <= 0.6))
        assert ds.select(failed=["11", "21"]).size == 16
        assert np.array_equal(ds.select(speed_kmh=lambda v: v > 130),
                              np.flatnonzero(lab["speed_kmh"] > 130))
        assert ds.select(speed_kmh=140).size == 0
        with pytest.raises(InputDataError, match="unknown label column 'speed'"):
            ds.select(speed=160)
        with pytest.raises(InputDataError, match="boolean array"):
            ds.select(speed_kmh=lambda v: 1)


def test_record_and_arrays_carry_lead_in_and_padding(dataset_file):
    with open_dataset(dataset_file) as ds:
        idx = ds.select(failed="none")
        rec = ds.record(int(idx[-1]))
        lab = ds.label_row(int(idx[-1]))
        assert rec.speed_kmh == lab["speed_kmh"]
        assert rec.analysis_start == lab["analysis_start"] > 0
        assert rec.metadata["labels"]["failed"] == "none"
        assert rec.n_samples == lab["n_samples"] and not np.isnan(rec.accelerations).any()
        X, labels = ds.arrays(idx[::-1])
        assert X.dtype == np.float32 and X.shape == (idx.size, 5, labels["n_samples"].max())
        assert np.array_equal(labels["failed"], ds.labels["failed"][idx[::-1]])
        for k, n in enumerate(labels["n_samples"]):
            assert not np.isnan(X[k, :, :n]).any() and np.isnan(X[k, :, n:]).all()
        np.testing.assert_array_equal(X[0, :, :rec.n_samples], rec.accelerations)
        lazy = ds.records(idx[:2])
        assert next(lazy).metadata["index"] == idx[0]
        with pytest.raises(InputDataError, match="integers in"):
            ds.record(99)


def test_the_context_manager_closes_the_file(dataset_file):
    with open_dataset(dataset_file) as ds:
        pass
    assert not ds._file.id.valid


def _partial(path, spec, indices):
    writer = DatasetWriter.create(path, spec)
    results, _ = _compute_batch(spec, list(indices), writer.compression)
    for index, chunk, labels, crc in results:
        writer.write(index, chunk, labels, crc)
    writer.close()  # no finish(): an interrupted run


def test_an_interrupted_file_is_reported_incomplete_and_resumes_to_the_same_data(
        dataset_file, tmp_path):
    path = tmp_path / "partial.h5"
    _partial(path, SPEC, [0, 3, 17])
    with pytest.raises(InputDataError, match="incomplete: 3 of 20 records"):
        open_dataset(path)
    with open_dataset(path, allow_incomplete=True) as ds:
        assert not ds.complete and ds.n_done == 3
        assert ds.select().tolist() == [0, 3, 17]
        assert ds.select(failed="none").tolist() == [0, 3]
        assert np.isnan(ds.labels["speed_kmh"][1])  # not-done rows are not silently zero
        with pytest.raises(InputDataError, match="not written yet"):
            ds.record(1)
    with h5py.File(path, "r") as f:
        assert f.attrs["complete"] == 0
    generate(SPEC, path)  # resume
    with open_dataset(path) as a, open_dataset(dataset_file) as b:
        assert a.complete
        xa, la = a.arrays()
        xb, lb = b.arrays()
    assert np.array_equal(xa, xb, equal_nan=True)
    assert all(np.array_equal(la[k], lb[k]) for k in la)


def test_resume_with_other_settings_is_an_error_that_names_them(dataset_file, tmp_path):
    path = tmp_path / "mismatch.h5"
    _partial(path, SPEC, [1])
    other = DatasetSpec.from_dict({**SPEC.to_dict(), "seed": 12})
    with pytest.raises(DamperwatchError, match=r"other settings .*seed: 11 vs 12"):
        generate(other, path)
    with pytest.raises(DamperwatchError, match="compression 'blosc2-lz4', not 'none'"):
        generate(SPEC, path, compression="none")
    with h5py.File(path, "r") as f:
        assert f["done"][()].sum() == 1  # untouched
    generate(other, path, overwrite=True)
    with open_dataset(path) as ds:
        assert ds.spec.seed == 12 and ds.complete


def test_a_foreign_existing_file_is_never_replaced_without_overwrite(tmp_path):
    path = tmp_path / "notes.h5"
    path.write_text("my notes")
    with pytest.raises(DamperwatchError, match="not a dataset this run can resume"):
        generate(SPEC, path)
    assert path.read_text() == "my notes"
    with pytest.raises(InputDataError, match="not an HDF5 file"):
        open_dataset(path)
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(InputDataError, match="not a damperwatch dataset"):
        open_dataset(tmp_path / "other.h5")
    with pytest.raises(InputDataError, match="does not exist"):
        open_dataset(tmp_path / "missing.h5")


@pytest.mark.parametrize("compression", [c for c in COMPRESSIONS if c != "blosc2-lz4"])
def test_every_compression_holds_the_same_data(dataset_file, tmp_path, compression):
    other = generate(SPEC, tmp_path / f"{compression}.h5", compression=compression)
    with open_dataset(other) as a, open_dataset(dataset_file) as b:
        assert a.compression == compression
        assert np.array_equal(a.arrays()[0], b.arrays()[0], equal_nan=True)
    if compression == "none":
        assert other.stat().st_size > dataset_file.stat().st_size
    if compression == "gzip":  # only the filters every HDF5 reader has (MATLAB, netCDF)
        with h5py.File(other, "r") as f:
            dcpl = f["accelerations"].id.get_create_plist()
            codes = [dcpl.get_filter(k)[0] for k in range(dcpl.get_nfilters())]
        assert codes == [h5py.h5z.FILTER_SHUFFLE, h5py.h5z.FILTER_DEFLATE]


def test_a_filter_this_h5py_lacks_is_named_with_the_fix(dataset_file, monkeypatch):
    real = h5py.h5z.filter_avail
    monkeypatch.setattr(h5py.h5z, "filter_avail", lambda code: code != BLOSC2_FILTER_ID
                        and real(code))
    with pytest.raises(InputDataError, match=r"Blosc2 .*pip install hdf5plugin.*gzip") as err:
        open_dataset(dataset_file)
    assert "\n" not in str(err.value)


def _doc():
    from pathlib import Path

    return (Path(__file__).resolve().parents[1] / "docs" / "datasets.md").read_text()


def test_the_documented_h5py_snippet_runs_on_a_real_file(dataset_file, tmp_path, monkeypatch):
    text = _doc()
    start = text.index("h5py:\n\n```python\n") + len("h5py:\n\n```python\n")
    snippet = text[start:text.index("```", start)]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "faults.h5").symlink_to(dataset_file)
    scope: dict = {}
    exec(snippet, scope)  # the reader's code, without damperwatch
    with open_dataset(dataset_file) as ds:
        rec = ds.record(7)
    assert np.array_equal(scope["acc"], rec.accelerations.astype(np.float32))
    assert scope["failed"] == rec.metadata["labels"]["failed"]
    assert scope["lead_in"] == int(rec.analysis_start * ds.fs)


def test_every_label_column_is_documented():
    from damperwatch.datasets.labels import LABEL_COLUMNS

    text = _doc()
    for name in LABEL_COLUMNS:
        family = name.split("_", 1)[0] + "_" if name.startswith(
            ("damping_", "spring_", "param_")) else name
        assert f"`{name}`" in text or f"`{family}" in text, name


def test_a_killed_writers_file_is_recovered_keeping_only_intact_records(dataset_file, tmp_path):
    from damperwatch.datasets.writer import DatasetWriter as Writer

    path = tmp_path / "killed.h5"
    writer = Writer.create(path, SPEC)
    results, _ = _compute_batch(SPEC, [2, 5, 6, 9], writer.compression)
    for index, chunk, labels, crc in results:
        writer.write(index, chunk, labels, crc)
    writer.commit()
    writer.file.close()  # dies without close(): writer_open stays 1
    with h5py.File(path, "r+") as f:
        assert f.attrs["writer_open"] == 1
        f["chunk_crc32"][5] ^= 1  # as if record 5's chunk were damaged
    with open_dataset(path, allow_incomplete=True) as ds:
        assert ds.killed and ds.n_done == 4
    resumed = Writer.resume(path, SPEC)
    try:
        assert resumed.recovered == 3
        assert resumed.missing().tolist() == [i for i in range(20) if i not in (2, 6, 9)]
    finally:
        resumed.close()
    generate(SPEC, path)
    with open_dataset(path) as a, open_dataset(dataset_file) as b:
        assert not a.killed and a.complete
        assert np.array_equal(a.arrays()[0], b.arrays()[0], equal_nan=True)
    assert not list(tmp_path.glob(".*recovering"))


def test_the_writeback_call_is_accepted_by_the_kernel(tmp_path):
    # DatasetWriter.write starts each chunk's writeback with sync_file_range; a wrong
    # signature or flag would fail silently (-1, EINVAL) and only cost time, so check it.
    import os
    import sys

    from damperwatch.datasets import writer

    start = writer._writeback_starter()
    if not sys.platform.startswith("linux"):
        assert start is None
        return
    path = tmp_path / "f.bin"
    path.write_bytes(b"x" * 65536)
    fd = os.open(path, os.O_RDONLY)  # the writer's own read-only descriptor
    try:
        assert start(fd, 0, 0, writer._SYNC_FILE_RANGE_WRITE) == 0
        assert start(fd, 0, 0, 1 << 20) == -1  # an unknown flag is refused: the call is real
    finally:
        os.close(fd)
