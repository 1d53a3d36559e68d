"""Evaluation: metrics against hand-counted cases, JSON and figures, the evaluate and train
commands."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import learning_spec

from damperwatch.cli import main
from damperwatch.datasets.generate import generate, record_for
from damperwatch.datasets.spec import Range
from damperwatch.datasets.store import open_dataset
from damperwatch.detectors.base import LABELS, DamperDetector
from damperwatch.detectors.evaluation import (
    batch_length,
    evaluate,
    format_report,
    hard_conditions_spec,
    truth_table,
    write_evaluation,
)
from damperwatch.exceptions import DamperwatchError, InputDataError, ParameterError
from damperwatch.records import Record

# Small training sets: fewer healthy records than a 1 % rate needs (the warning is
# tested in test_detectors_classifiers.py).
pytestmark = pytest.mark.filterwarnings("ignore:the decision threshold is set on")

PNG = b"\x89PNG\r\n\x1a\n"


class ScriptedDetector(DamperDetector):
    """Test double: answers from a script keyed by the record's ``metadata["key"]``."""

    name = "scripted"

    def __init__(self, answers=None, threshold=0.5):
        self.answers = answers
        self.threshold = threshold

    def fit(self, records=None, y=None):
        self.fitted_ = True
        return self

    def class_scores(self, records):
        out = np.zeros((len(records), len(LABELS)))
        for i, rec in enumerate(records):
            out[i, LABELS.index(self.answers[rec.metadata["key"]][0])] = 1.0
        return out

    def remaining_fraction(self, records, labels):
        return np.array([1.0 if lab == "none" else self.answers[r.metadata["key"]][1]
                         for r, lab in zip(records, labels)])


def _record(key, failed, level, speed):
    labels = {"failed": failed, "speed_kmh": speed, "seed": key, "realisation": 0,
              **{f"damping_{c}": 1.0 for c in ("11", "12", "21", "22")}}
    if failed != "none":
        labels[f"damping_{failed}"] = level
    return Record(np.zeros((1, 10)), 100.0, ("B11",), speed, 0.0,
                  {"labels": labels, "key": key})


@pytest.fixture()
def scripted():
    # (true failed, true level, speed) -> (predicted, estimated remaining)
    cases = [
        ("none", 1.0, 80.0, "none", 1.0),
        ("none", 1.0, 80.0, "21", 0.7),    # false alarm at 80 km/h
        ("none", 1.0, 140.0, "none", 1.0),
        ("none", 1.0, 140.0, "none", 1.0),
        ("11", 0.0, 80.0, "11", 0.1),
        ("11", 0.0, 140.0, "11", 0.0),
        ("12", 0.4, 140.0, "22", 0.5),     # wrong damper
        ("21", 0.6, 140.0, "21", 0.5),
        ("22", 0.8, 80.0, "none", 1.0),    # missed
        ("22", 0.8, 200.0, "none", 1.0),   # missed, outside the target speeds
        ("11", 0.2, 140.0, "11", 0.2),
    ]
    records = [_record(i, f, lv, v) for i, (f, lv, v, _, _) in enumerate(cases)]
    answers = {i: (p, r) for i, (_, _, _, p, r) in enumerate(cases)}
    return records, ScriptedDetector(answers).fit()


def test_metrics_match_hand_counts(scripted):
    records, det = scripted
    m = evaluate({"s": det}, records)["detectors"]["s"]
    conf = np.array(m["confusion"]["matrix"])
    assert conf.sum() == 11
    assert conf[0, 0] == 3 and conf[0, LABELS.index("21")] == 1
    assert conf[LABELS.index("12"), LABELS.index("22")] == 1
    assert conf[LABELS.index("22"), 0] == 2
    assert m["accuracy"] == pytest.approx(7 / 11)
    assert m["false_alarm_rate"] == pytest.approx(1 / 4)
    assert m["missed_detection_rate"] == pytest.approx(2 / 7)
    assert m["isolation_accuracy"] == pytest.approx(4 / 7)
    assert m["isolation_by_level"]["0.0"] == {"value": 1.0, "n": 2}
    assert m["isolation_by_level"]["0.8"] == {"value": 0.0, "n": 2}
    assert m["isolation_by_speed"]["140"] == {"value": 0.75, "n": 4}
    assert m["false_alarm_by_speed"]["80"] == {"value": 0.5, "n": 2}
    # Severity given the true damper: |0.1-0| |0-0| |0.5-0.4| |0.5-0.6| |1-0.8| x2 |0.2-0.2|.
    assert m["severity_mae"] == pytest.approx((0.1 + 0 + 0.1 + 0.1 + 0.2 + 0.2 + 0) / 7)
    # For the records whose damper was isolated: 11 (x3) and 21.
    assert m["severity_mae_detected"] == pytest.approx((0.1 + 0 + 0.1 + 0) / 4)
    t = m["targets"]
    assert t["isolation_le_0.4"]["value"] == pytest.approx(3 / 4)   # 200 km/h left out
    assert t["isolation_0.8"] == {**t["isolation_0.8"], "value": 0.0, "n": 1, "met": False}
    assert t["false_alarm_rate"]["met"] is False
    assert t["severity_mae"]["value"] == pytest.approx(0.5 / 6)  # the 200 km/h 0.2 left out


def test_two_failed_dampers_are_left_out(scripted):
    records, det = scripted
    extra = _record(99, "11+22", 0.0, 140.0)
    det.answers[99] = ("11", 0.0)
    result = evaluate({"s": det}, [*records, extra])
    assert result["n_excluded"] == 1 and result["n_records"] == 11


def test_files_are_written_atomically_and_not_overwritten(tmp_path, scripted):
    records, det = scripted
    result = evaluate([det], records, output_dir=tmp_path / "out")
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert names == {"evaluation.json", "confusion.png", "accuracy_vs_severity.png",
                     "accuracy_vs_speed.png"}
    assert json.loads((tmp_path / "out" / "evaluation.json").read_text()) == json.loads(
        json.dumps(result))
    for name in names - {"evaluation.json"}:
        assert (tmp_path / "out" / name).read_bytes()[:8] == PNG
    before = (tmp_path / "out" / "evaluation.json").stat().st_mtime_ns
    with pytest.raises(DamperwatchError, match="already exists"):
        write_evaluation(result, tmp_path / "out", overwrite=False)
    assert (tmp_path / "out" / "evaluation.json").stat().st_mtime_ns == before
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.endswith(".part")]


def test_report_names_detectors_and_targets(scripted):
    records, det = scripted
    text = format_report(evaluate({"alpha": det, "beta": det}, records))
    assert "alpha" in text and "beta" in text
    assert ">= 99%" in text and "<= 1%" in text and "60-160 km/h" in text


def test_bad_inputs_are_refused(scripted):
    records, det = scripted
    with pytest.raises(ParameterError, match="no detectors"):
        evaluate({}, records)
    with pytest.raises(ParameterError, match="not a damperwatch detector"):
        evaluate({"x": object()}, records)
    with pytest.raises(InputDataError, match="labels"):
        evaluate([det], records, labels={"failed": ["none"]})


def test_truth_table_sources():
    rec = _record(0, "21", 0.4, 120.0)
    t = truth_table([rec])
    assert t["failed"][0] == "21" and t["remaining"][0] == 0.4 and t["speed_kmh"][0] == 120
    t = truth_table([rec], ["none"])
    assert t["failed"][0] == "none" and t["remaining"][0] == 1.0
    t = truth_table(None, {"failed": np.array(["12"]), "damping_12": np.array([0.2]),
                           "speed_kmh": np.array([90.0])})
    assert t["remaining"][0] == 0.2
    bare = Record(np.zeros((1, 10)), 100.0, ("B11",), 100.0)
    with pytest.raises(InputDataError, match="no label"):
        truth_table([bare])


def test_hard_conditions_spec_covers_the_hard_conditions():
    spec = hard_conditions_spec(realisations=2, seed=4)
    assert spec.synthesis == ("gaussian",)
    assert isinstance(spec.sigma, Range) and spec.sigma.high >= 1.5 * spec.sigma.low
    assert isinstance(spec.cross_level, Range) and spec.cross_level.low == 0
    assert 0 < spec.cross_level_zero_share < 1 and spec.speed_error == 0.03
    assert isinstance(spec.speeds, Range) and (spec.speeds.low, spec.speeds.high) == (60, 160)
    assert spec.damper_tolerance > 0 and spec.spring_tolerance > 0
    assert spec.parameter_perturbation > 0 and spec.noise_abs > 0 and spec.noise_rel > 0
    assert spec.n_records == 50 and spec.seed == 4
    counts = {}
    for s in spec.states:
        counts[s.failed] = counts.get(s.failed, 0) + 1
    assert counts == {"none": 5, "11": 5, "12": 5, "21": 5, "22": 5}
    # A record of it: the bogie is off nominal and the healthy dampers differ.
    labels = record_for(spec, 0).metadata["labels"]
    assert labels["failed"] == "none"
    assert len({labels[f"damping_{c}"] for c in ("11", "12", "21", "22")}) == 4
    assert labels["param_m_b"] != 2700.0


SMALL = learning_spec(speeds=(100.0, 130.0, 160.0), noise_abs=0.01, healthy_repeats=2,
                      realisations=2, seed=31)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return generate(SMALL, tmp_path_factory.mktemp("eval") / "small.h5", progress=False)


def test_dataset_and_record_list_give_the_same_result(dataset):
    from damperwatch.detectors.classifiers import ClassifierDetector

    with open_dataset(dataset) as ds:
        det = ClassifierDetector().fit(ds.records())
        indices = np.arange(0, len(ds), 3)
        from_file = evaluate({"c": det}, ds, indices=indices, batch_size=5)
        records = [ds.record(int(i)) for i in indices]
    from_list = evaluate({"c": det}, records)
    a, b = from_file["detectors"]["c"], from_list["detectors"]["c"]
    assert a["confusion"] == b["confusion"]
    assert a["severity_mae"] == pytest.approx(b["severity_mae"])


def test_batches_shrink_so_that_every_worker_gets_some():
    assert batch_length(60, 64, n_jobs=1) == 64
    assert batch_length(60, 64, n_jobs=2) == 8  # 4 batches per worker
    assert batch_length(10_000, 64, n_jobs=2) == 64  # never above batch_size
    assert batch_length(3, 64, n_jobs=2) == 1


def test_result_does_not_depend_on_the_batching(dataset):
    # What makes the smaller batches of n_jobs > 1 safe: every figure but the timing
    # is the same for one 64-record batch and batches of 4.
    from damperwatch.detectors.rms import RMSDetector

    with open_dataset(dataset) as ds:
        indices = np.arange(0, len(ds), 2)
        det = RMSDetector().fit(None)
        one, many = (evaluate({"rms": det}, ds, indices=indices, batch_size=b)
                     for b in (64, 4))
    for result in (one, many):
        for metrics in result["detectors"].values():
            metrics.pop("seconds_per_record", None)
    assert len(indices) > 4
    assert json.dumps(one, sort_keys=True, default=str) == \
        json.dumps(many, sort_keys=True, default=str)


def test_two_workers_give_the_result_of_one(dataset):
    from damperwatch.detectors.rms import RMSDetector

    with open_dataset(dataset) as ds:
        indices = np.arange(0, len(ds), 2)
        det = RMSDetector().fit(None)
        one, two = (evaluate({"rms": det}, ds, indices=indices, n_jobs=j) for j in (1, 2))
    for result in (one, two):
        for metrics in result["detectors"].values():
            metrics.pop("seconds_per_record", None)
    assert json.dumps(one, sort_keys=True, default=str) == \
        json.dumps(two, sort_keys=True, default=str)


def test_train_and_evaluate_commands(tmp_path, dataset, capsys):
    model = tmp_path / "clf.skops"
    assert main(["train", str(dataset), "--detector", "classifier", "-o", str(model)]) == 0
    assert model.exists()
    out = tmp_path / "ev"
    assert main(["evaluate", str(dataset), "--detector", "rms", "--model", str(model),
                 "--max-records", "12", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rms" in text and "classifier" in text and "false alarms" in text
    result = json.loads((out / "evaluation.json").read_text())
    assert set(result["detectors"]) == {"rms", "classifier"}
    assert result["n_records"] == 12
    assert (out / "accuracy_vs_speed.png").read_bytes()[:8] == PNG
    # A second run into the same folder needs --overwrite.
    assert main(["evaluate", str(dataset), "--model", str(model), "--detector", "classifier",
                 "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and err.count("\n") == 1


def test_evaluate_classifier_without_model_is_one_line(dataset, tmp_path, capsys):
    assert main(["evaluate", str(dataset), "--detector", "classifier", "-o",
                 str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--model" in err and err.count("\n") == 1 and "Traceback" not in err


def test_evaluate_scores_each_record_once(dataset, monkeypatch):
    # The verdict and the severity of the true damper come from one pass: the RMS
    # detector's per-record intensity fit runs once per record, not twice.
    from damperwatch.detectors.rms import RMSDetector

    calls = []
    fit_hypotheses = RMSDetector._fit_hypotheses

    def counted(self, *args, **kwargs):
        calls.append(kwargs.get("only_nominal", False))
        return fit_hypotheses(self, *args, **kwargs)

    monkeypatch.setattr(RMSDetector, "_fit_hypotheses", counted)
    det = RMSDetector().fit(None)
    assert calls == []
    with open_dataset(dataset) as ds:
        failed = ds.labels["failed"]
        indices = np.concatenate([np.flatnonzero(failed == "none")[:3],
                                  np.flatnonzero(np.isin(failed, LABELS[1:]))[:4]])
        result = evaluate({"rms": det}, ds, indices=indices, batch_size=3)
    assert result["n_records"] == 7
    assert len(calls) == 7
    # The severity given the true damper is still reported, from that same pass.
    assert result["detectors"]["rms"]["severity_mae"] is not None
