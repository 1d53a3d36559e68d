"""The Dask path: joblib's Dask backend on a local cluster gives the same file."""

import numpy as np
import pytest

from damperwatch.datasets import DatasetSpec, generate, open_dataset
from damperwatch.exceptions import DamperwatchError

distributed = pytest.importorskip("distributed")

SPEC = DatasetSpec(corners=("12", "22"), levels=(0.4,), speeds=(140.0, 160.0), length=400.0,
                   realisations=2, damper_tolerance=0.05, seed=21)


def test_dask_cluster_generation_equals_the_local_one(tmp_path):
    local = generate(SPEC, tmp_path / "local.h5", n_jobs=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster):
        remote = generate(SPEC, tmp_path / "dask.h5", n_jobs=-1, backend="dask", batch_size=2)
    with open_dataset(local) as a, open_dataset(remote) as b:
        xa, la = a.arrays()
        xb, lb = b.arrays()
    assert np.array_equal(xa, xb, equal_nan=True)
    for name in la:
        assert np.array_equal(la[name], lb[name]), name


def test_dask_backend_without_a_client_says_how_to_start_one(tmp_path):
    with pytest.raises(DamperwatchError, match="running Client"):
        generate(SPEC, tmp_path / "x.h5", n_jobs=-1, backend="dask")
    assert not (tmp_path / "x.h5").exists()
