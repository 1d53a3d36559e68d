"""Model files: skops round trip of every detector, refusal of foreign and unsafe files."""

from __future__ import annotations

import importlib.util
import pickle
import zipfile

import numpy as np
import pytest
import skops.io
from conftest import learning_spec
from sklearn.preprocessing import StandardScaler

from damperwatch.cli import main
from damperwatch.datasets.generate import generate, record_for
from damperwatch.detectors.persistence import (
    FORMAT,
    FORMAT_VERSION,
    load_detector,
    save_detector,
)
from damperwatch.detectors.registry import DETECTORS, make_detector
from damperwatch.exceptions import DamperwatchError, ModelFileError

# Small training sets: fewer healthy records than a 1 % rate needs (the warning is
# tested in test_detectors_classifiers.py).
pytestmark = pytest.mark.filterwarnings("ignore:the decision threshold is set on")

SPEC = learning_spec(speeds=(110.0, 140.0), healthy_repeats=2, realisations=2, seed=41)

NAMES = [pytest.param(n, marks=pytest.mark.skipif(
    importlib.util.find_spec(DETECTORS[n].partition(":")[0]) is None,
    reason=f"module of detector {n!r} does not exist yet")) for n in DETECTORS]


@pytest.fixture(scope="module")
def records():
    return [record_for(SPEC, i) for i in range(SPEC.n_records)]


class Untrusted:
    """A type no damperwatch model may hold."""

    def __init__(self):
        self.value = 1


class Boom:
    """Unpickling this would create a file: proof that a pickle was never loaded."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.mark.parametrize("name", NAMES)
def test_round_trip_gives_the_same_scores(name, records, tmp_path):
    labels = [r.metadata["labels"]["failed"] for r in records]
    det = make_detector(name).fit(records, labels)
    path = save_detector(det, tmp_path / f"{name}.skops")
    assert zipfile.is_zipfile(path)
    back = load_detector(path)
    assert type(back) is type(det) and back.get_params().keys() == det.get_params().keys()
    probe = records[::5]
    np.testing.assert_allclose(back.class_scores(probe), det.class_scores(probe), rtol=1e-12)
    np.testing.assert_array_equal(back.predict(probe), det.predict(probe))


def test_file_holds_format_marker_and_version(records, tmp_path):
    det = make_detector("classifier").fit(records)
    path = save_detector(det, tmp_path / "m.skops")
    payload = skops.io.load(path, trusted=skops.io.get_untrusted_types(file=path))
    assert payload["format"] == FORMAT and payload["format_version"] == FORMAT_VERSION
    assert payload["detector_name"] == "classifier" and payload["damperwatch_version"]


def test_never_overwrites_without_asking(records, tmp_path):
    det = make_detector("classifier").fit(records)
    path = tmp_path / "m.skops"
    path.write_bytes(b"keep me")
    with pytest.raises(DamperwatchError, match="already exists"):
        save_detector(det, path)
    assert path.read_bytes() == b"keep me"
    save_detector(det, path, overwrite=True)
    assert zipfile.is_zipfile(path)


def test_unfitted_and_foreign_objects_are_not_saved(tmp_path):
    with pytest.raises(ModelFileError, match="not fitted"):
        save_detector(make_detector("classifier"), tmp_path / "a.skops")
    with pytest.raises(ModelFileError, match="only save damperwatch detectors"):
        save_detector(StandardScaler(), tmp_path / "b.skops")
    assert not list(tmp_path.iterdir())


def test_detector_holding_an_untrusted_type_is_not_written(records, tmp_path):
    det = make_detector("classifier").fit(records)
    det.extra_ = Untrusted()
    with pytest.raises(ModelFileError, match="Untrusted"):
        save_detector(det, tmp_path / "m.skops")
    assert not list(tmp_path.iterdir())  # no file, no temporary left behind


def test_random_bytes_are_refused(tmp_path):
    path = tmp_path / "noise.skops"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(ModelFileError, match="not a damperwatch model file"):
        load_detector(path)


def test_pickle_is_never_loaded(tmp_path):
    marker = tmp_path / "unpickled"
    path = tmp_path / "model.pkl"
    path.write_bytes(pickle.dumps(Boom(str(marker))))
    with pytest.raises(ModelFileError, match="never loads pickle"):
        load_detector(path)
    assert not marker.exists()


def test_skops_file_with_an_untrusted_type_is_refused(tmp_path):
    path = tmp_path / "evil.skops"
    skops.io.dump({"format": FORMAT, "format_version": 1, "detector": Untrusted()}, path)
    with pytest.raises(ModelFileError, match=r"does not trust.*Untrusted"):
        load_detector(path)


def test_skops_file_of_something_else_is_refused(tmp_path):
    path = tmp_path / "scaler.skops"
    skops.io.dump(StandardScaler().fit([[0.0], [1.0]]), path)
    with pytest.raises(ModelFileError, match="not a damperwatch model"):
        load_detector(path)
    path = tmp_path / "nodetector.skops"
    skops.io.dump({"format": FORMAT, "format_version": 1, "detector": StandardScaler()}, path)
    with pytest.raises(ModelFileError, match="no damperwatch detector"):
        load_detector(path)


def test_newer_format_and_missing_file_are_refused(tmp_path):
    path = tmp_path / "future.skops"
    skops.io.dump({"format": FORMAT, "format_version": FORMAT_VERSION + 1}, path)
    with pytest.raises(ModelFileError, match="upgrade damperwatch"):
        load_detector(path)
    with pytest.raises(ModelFileError, match="does not exist"):
        load_detector(tmp_path / "nothing.skops")


def test_train_command_writes_atomically_and_never_overwrites(tmp_path, capsys):
    data = generate(SPEC, tmp_path / "d.h5", progress=False)
    model = tmp_path / "m.skops"
    assert main(["train", str(data), "--detector", "rms", "-o", str(model)]) == 0
    assert isinstance(load_detector(model), type(make_detector("rms")))
    capsys.readouterr()  # the first run's output (a warning: 8 healthy records for 1 %)
    stamp = model.stat().st_mtime_ns
    assert main(["train", str(data), "-o", str(model)]) == 2
    err = capsys.readouterr().err
    assert "--overwrite" in err and err.count("\n") == 1
    assert model.stat().st_mtime_ns == stamp
    assert main(["train", str(data), "-o", str(model), "--overwrite"]) == 0
    assert type(load_detector(model)).__name__ == "ClassifierDetector"
    assert main(["train", str(data), "--detector", "rms", "--model", "hgb", "-o",
                 str(tmp_path / "x.skops")]) == 2
    assert "only to --detector classifier" in capsys.readouterr().err
