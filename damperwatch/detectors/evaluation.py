"""Evaluation of detectors on held-out records: confusion, isolation, false alarms,
severity error; JSON and PNG figures.

Ground truth comes from each record's ``metadata["labels"]`` (datasets) or
the simulator's metadata, or from a labels table (``Dataset.labels``).  The
issue's targets are checked at 60-160 km/h:

* right damper >= 99 % when it keeps <= 40 % of c_b, >= 95 % at 60 %, >= 80 % at 80 %;
* false alarms on healthy records <= 1 %;
* severity mean absolute error <= 0.1 (fraction of c_b).

``hard_conditions_spec`` (defined in :mod:`damperwatch.datasets.conditions`,
re-exported here) describes a dataset that covers what a real line does and
the paper's world does not: Gaussian synthesis, a track quality that varies
and is unknown, cross-level from none to 1 mm, per-corner tolerances of the
healthy springs and dampers, a test bogie up to 10 % off the detector's model,
a logged speed up to 3 % off, and sensor noise.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import numpy as np
from sklearn.utils.validation import check_is_fitted

from damperwatch.datasets.conditions import TARGET_SPEEDS, hard_conditions_spec
from damperwatch.detectors.base import FAULT_LABELS, LABELS, DamperDetector, check_records
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators.dofs import CORNERS

__all__ = [
    "SPEED_BIN",
    "TARGETS",
    "TARGET_SPEEDS",
    "batch_length",
    "evaluate",
    "format_report",
    "hard_conditions_spec",
    "label_rows",
    "record_labels",
    "truth_table",
    "write_evaluation",
]

#: Width [km/h] of the speed bins of the per-speed results when speeds are drawn
#: from a range (more than 12 distinct values).
SPEED_BIN = 10.0
#: The issue's targets: (name, metric, bound, direction).
TARGETS: tuple[tuple[str, str, float, str], ...] = (
    ("right damper at <= 40 % remaining", "isolation_le_0.4", 0.99, ">="),
    ("right damper at 60 % remaining", "isolation_0.6", 0.95, ">="),
    ("right damper at 80 % remaining", "isolation_0.8", 0.80, ">="),
    ("false alarms on healthy records", "false_alarm_rate", 0.01, "<="),
    ("severity mean absolute error", "severity_mae", 0.10, "<="),
)


# Ground truth ---------------------------------------------------------------------------


def record_labels(record: Record) -> dict:
    """The label dict of one record: ``metadata["labels"]`` (datasets), else one made
    from the simulator's metadata, else an empty dict.

    Parameters
    ----------
    record : Record
        The record whose ``metadata`` carries the labels.
    """
    meta = record.metadata or {}
    if isinstance(meta.get("labels"), Mapping):
        return dict(meta["labels"])
    if "failed" in meta:
        out = {"failed": meta["failed"], "speed_kmh": record.speed_kmh,
               "seed": meta.get("seed", -1)}
        for corner, value in (meta.get("damping_fractions") or {}).items():
            out[f"damping_{corner}"] = value
        return out
    return {"speed_kmh": record.speed_kmh}


def _remaining(failed: str, damping: Mapping[str, float]) -> float:
    if failed == "none":
        return 1.0
    names = failed.split("+")
    values = [damping.get(f"damping_{c}") for c in names]
    if any(v is None for v in values) or any(c not in CORNERS for c in names):
        return math.nan
    return float(min(values))


def _plain(value):
    return value.item() if hasattr(value, "item") else value


def label_rows(rows: Sequence[Mapping], y=None) -> dict[str, np.ndarray]:
    """Ground truth from per-record label dicts (``record_labels``) and/or ``y``.

    See :func:`truth_table`; ``rows`` are used where ``y`` does not say.

    Parameters
    ----------
    rows : sequence of mapping
        Per-record label dicts, as from :func:`record_labels`.
    y : optional
        ``None``, a table mapping column to array, a sequence of label dicts or a
        sequence of label strings; see :func:`truth_table`.
    """
    rows = [dict(r) for r in rows]
    if y is None:
        table = rows
    elif isinstance(y, Mapping):
        if "failed" not in y:
            raise InputDataError("the labels table has no 'failed' column")
        columns = {k: np.asarray(v) for k, v in y.items()}
        table = [{k: _plain(v[i]) for k, v in columns.items()}
                 for i in range(len(columns["failed"]))]
    else:
        y = list(y)
        if all(isinstance(v, str) for v in y):
            table = [{**(rows[i] if i < len(rows) else {}), "failed": lab}
                     for i, lab in enumerate(y)]
        elif all(isinstance(v, Mapping) for v in y):
            table = [dict(v) for v in y]
        else:
            raise InputDataError("labels must be a table, a list of label dicts or a list of "
                                 "label strings")
    if rows and len(table) != len(rows):
        raise InputDataError(f"{len(table)} labels given for {len(rows)} records")
    failed = np.asarray([str(_plain(r.get("failed", ""))) for r in table], dtype=object)
    if np.any(failed == ""):
        raise InputDataError("a record carries no label (metadata['labels']['failed']); give "
                             "the labels explicitly")
    remaining = np.asarray([_remaining(f, r) for f, r in zip(failed, table)], dtype=float)
    speed = np.asarray([math.nan if r.get("speed_kmh") is None else float(r["speed_kmh"])
                        for r in table], dtype=float)
    realisation = np.asarray([int(r.get("realisation", -1)) for r in table])
    seed = np.asarray([int(r.get("seed", -1)) for r in table])
    return {"failed": failed, "remaining": remaining, "speed_kmh": speed,
            "realisation": realisation, "seed": seed}


def truth_table(records: Iterable[Record] | None = None, y=None) -> dict[str, np.ndarray]:
    """Ground truth per record as arrays.

    Parameters
    ----------
    records : iterable of Record, optional
        Labels come from each record's ``metadata["labels"]`` (or the
        simulator's metadata) where ``y`` does not give them.
    y : optional
        ``None`` (labels from the records); a table mapping column to array
        (``Dataset.labels``); a sequence of label dicts; or a sequence of label
        strings ("none", "11", ...; remaining fractions then from the records).

    Returns
    -------
    dict of str to ndarray, each shape (n_records,)
        ``failed`` (str), ``remaining`` (remaining damping fraction of the
        failed damper, the smallest if several; 1.0 for "none"; NaN if
        unknown), ``speed_kmh``, ``realisation`` (index within the dataset's
        grid cell; -1 if unknown) and ``seed`` (track seed; -1 if unknown).
    """
    rows = [record_labels(r) for r in records] if records is not None else []
    return label_rows(rows, y)


# Running the detectors ------------------------------------------------------------------


def _batches(data, indices, batch_size: int) -> Iterator[list[Record]]:
    if isinstance(data, Sequence):
        chosen = [data[i] for i in indices]
        for start in range(0, len(chosen), batch_size):
            yield chosen[start:start + batch_size]
        return
    batch: list[Record] = []
    for rec in data.records(list(indices)):
        batch.append(rec)
        if len(batch) == batch_size:
            yield batch
            batch = []
    if batch:
        yield batch


#: Batches per worker when ``evaluate`` runs on several: enough to share the records
#: evenly (one 64-record batch kept a 60-record evaluation on one worker).
BATCHES_PER_WORKER = 4


def batch_length(n_records: int, batch_size: int, n_jobs: int = 1) -> int:
    """Records per detector call of :func:`evaluate`: ``batch_size``, fewer for many workers.

    With one process every batch is ``batch_size`` records.  With ``n_jobs``
    workers (joblib; -1 = all cores) a batch holds at most
    ``ceil(n_records / (BATCHES_PER_WORKER * workers))`` records, so that each
    worker gets about ``BATCHES_PER_WORKER`` batches.  A record's result does
    not depend on the batch it is scored in.

    Parameters
    ----------
    n_records : int
        Records to score.
    batch_size : int
        Most records per call.
    n_jobs : int
        Worker processes.

    Returns
    -------
    int
        Records per batch, >= 1.
    """
    if n_jobs == 1:
        return max(1, int(batch_size))
    from damperwatch._forkmap import workers_for

    workers = workers_for(n_jobs)
    share = -(-int(n_records) // (BATCHES_PER_WORKER * workers))
    return max(1, min(int(batch_size), share))


def _run_batch(detector: DamperDetector, records: list[Record], failed: np.ndarray) -> dict:
    # One scoring pass per record: the verdicts and the severity of the true damper come
    # from the same evidence (``detect`` followed by ``remaining_fraction`` scored every
    # record twice; for the model-based detectors that is the whole cost).
    check_is_fitted(detector)
    records = check_records(records)
    true_labels = np.where(np.isin(failed, FAULT_LABELS), failed, "none")
    start = time.perf_counter()
    scores, remaining_of = detector._scores_and_remaining(records)
    detections = detector.verdicts(scores, remaining_of)
    elapsed = time.perf_counter() - start
    given_truth = remaining_of(list(true_labels))
    return {
        "label": np.asarray([d.damper for d in detections], dtype=object),
        "remaining": np.asarray([d.remaining_fraction for d in detections]),
        "fault_score": np.asarray([d.fault_score for d in detections]),
        "scores": np.asarray([[d.scores[k] for k in LABELS] for d in detections]),
        "remaining_given_truth": np.asarray(given_truth, dtype=float),
        "seconds": elapsed,
    }


def _rate(mask: np.ndarray, hit: np.ndarray) -> dict:
    n = int(mask.sum())
    return {"value": float(hit[mask].mean()) if n else None, "n": n}


def _metrics(out: dict, truth: dict[str, np.ndarray], speeds: tuple[float, float]) -> dict:
    failed, remaining, speed = truth["failed"], truth["remaining"], truth["speed_kmh"]
    pred = out["label"]
    healthy, faulty = failed == "none", failed != "none"
    right = pred == failed
    in_range = (speed >= speeds[0] - 1e-9) & (speed <= speeds[1] + 1e-9)  # before binning
    level = np.round(remaining, 1)
    matrix = np.zeros((len(LABELS), len(LABELS)), dtype=int)
    for t, p in zip(failed, pred):
        matrix[LABELS.index(t), LABELS.index(p)] += 1
    sev_err = np.abs(out["remaining_given_truth"] - remaining)
    detected_right = faulty & right
    levels = sorted(set(level[faulty].tolist()))
    # Speeds drawn from a range: 10 km/h bins, keyed by their centre.
    if len(set(speed.tolist())) > 12:
        speed = (np.floor(speed / SPEED_BIN) + 0.5) * SPEED_BIN
    speed_values = sorted(set(speed.tolist()))
    result = {
        "n_records": len(failed),
        "n_healthy": int(healthy.sum()),
        "n_failed": int(faulty.sum()),
        "seconds_per_record": out["seconds"] / max(len(failed), 1),
        "confusion": {"labels": list(LABELS), "matrix": matrix.tolist(),
                      "rows": "true label", "columns": "predicted label"},
        "accuracy": float(right.mean()),
        "isolation_accuracy": _rate(faulty, right)["value"],
        "false_alarm_rate": _rate(healthy, pred != "none")["value"],
        "missed_detection_rate": _rate(faulty, pred == "none")["value"],
        "severity_mae": float(sev_err[faulty].mean()) if faulty.any() else None,
        "severity_mae_detected": float(np.abs(out["remaining"] - remaining)[detected_right]
                                       .mean()) if detected_right.any() else None,
        "isolation_by_level": {f"{lv:.1f}": _rate(faulty & (level == lv), right)
                               for lv in levels},
        "isolation_by_speed": {f"{v:g}": _rate(faulty & (speed == v), right)
                               for v in speed_values},
        "false_alarm_by_speed": {f"{v:g}": _rate(healthy & (speed == v), pred != "none")
                                 for v in speed_values},
        "severity_mae_by_level": {f"{lv:.1f}": {
            "value": float(sev_err[faulty & (level == lv)].mean()),
            "n": int((faulty & (level == lv)).sum())} for lv in levels},
    }
    # The targets, at the target speeds only.
    ranged = {
        "isolation_le_0.4": _rate(faulty & in_range & (level <= 0.4), right),
        "isolation_0.6": _rate(faulty & in_range & (level == 0.6), right),
        "isolation_0.8": _rate(faulty & in_range & (level == 0.8), right),
        "false_alarm_rate": _rate(healthy & in_range, pred != "none"),
        "severity_mae": {"value": float(sev_err[faulty & in_range].mean())
                         if (faulty & in_range).any() else None,
                         "n": int((faulty & in_range).sum())},
    }
    targets = {}
    for name, key, bound, sense in TARGETS:
        value = ranged[key]["value"]
        met = None if value is None else (value >= bound if sense == ">=" else value <= bound)
        targets[key] = {"description": name, "value": value, "bound": bound, "sense": sense,
                        "met": met, "n": ranged[key]["n"]}
    result["targets"] = targets
    result["target_speeds_kmh"] = list(speeds)
    return result


def evaluate(
    detectors: Mapping[str, DamperDetector] | Sequence[DamperDetector],
    data,
    indices: Iterable[int] | None = None,
    labels=None,
    output_dir: str | os.PathLike | None = None,
    speeds: tuple[float, float] = TARGET_SPEEDS,
    batch_size: int = 64,
    n_jobs: int = 1,
    overwrite: bool = True,
) -> dict:
    """Run fitted detectors on labelled records and measure them.

    Parameters
    ----------
    detectors : mapping of name to detector, or sequence of detectors
        Fitted detectors; a sequence is named by each detector's ``name``.
    data : Dataset or sequence of Record
        Held-out records (a :class:`~damperwatch.datasets.store.Dataset` is
        read lazily, in batches).
    indices : iterable of int, optional
        Records of ``data`` to use (default all).
    labels : optional
        Ground truth, as for :func:`truth_table`; default the dataset's labels
        table or the records' metadata.
    output_dir : path-like, optional
        Write ``evaluation.json`` and the PNG figures there (see
        :func:`write_evaluation`).
    speeds : (float, float)
        Speed range [km/h] over which the targets are checked.
    batch_size : int
        Most records per detector call.  With ``n_jobs`` other than 1 the
        batches are made smaller when needed, so that every worker gets a few
        (:func:`batch_length`); results do not depend on the batching.
    n_jobs : int
        Worker processes over batches (-1 = all cores): forked from this one
        on Linux (:mod:`damperwatch._forkmap`; they inherit the detectors),
        joblib's otherwise or inside a ``joblib.parallel_config`` of another
        backend.  The same results for any number.
    overwrite : bool
        Replace existing output files.

    Returns
    -------
    dict
        ``{"detectors": {name: metrics}, "n_records": ..., "n_excluded": ...,
        "label_counts": ...}``; metrics hold the confusion matrix over
        ``LABELS`` (rows true, columns predicted), accuracy, isolation accuracy
        per level and per speed, false-alarm rate (overall and per speed),
        severity MAE given the true damper (overall and per level) and for
        the records whose damper was isolated, seconds per record, and the
        issue's targets with ``met`` flags.  Records with two failed dampers
        are left out (counted in ``n_excluded``).
    """
    from joblib import Parallel, delayed

    if isinstance(detectors, Mapping):
        named = dict(detectors)
    else:
        named = {}
        for det in detectors:
            if det.name in named:
                raise ParameterError(f"two detectors are named {det.name!r}; pass a dict")
            named[det.name] = det
    if not named:
        raise ParameterError("no detectors to evaluate")
    for name, det in named.items():
        if not isinstance(det, DamperDetector):
            raise ParameterError(f"{name!r} is a {type(det).__name__}, not a damperwatch detector")
    if isinstance(data, Record):
        data = [data]
    n_total = len(data)
    chosen = np.arange(n_total) if indices is None else np.asarray(list(indices), dtype=int)
    if labels is None and not isinstance(data, Sequence):
        labels = data.labels
    if labels is None:
        truth = truth_table([data[i] for i in chosen], None)
    else:
        full = truth_table(None, labels)
        if len(full["failed"]) != n_total:
            raise InputDataError(f"{len(full['failed'])} labels given for {n_total} records")
        truth = {k: v[chosen] for k, v in full.items()}
    single = np.isin(truth["failed"], LABELS)
    if not single.any():
        raise InputDataError("no record with a single failed damper or a healthy bogie to "
                             "evaluate on")
    use = chosen[single]
    truth = {k: v[single] for k, v in truth.items()}
    # Records in order of speed: model-based detectors cache their models per
    # speed, so neighbouring records in a batch (and in a worker) share them.
    order = np.argsort(truth["speed_kmh"], kind="stable")
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    failed_sorted = truth["failed"][order]
    batch_size = batch_length(len(use), batch_size, n_jobs)
    bounds = np.arange(0, len(use), batch_size)
    result = {"n_records": len(use), "n_excluded": int((~single).sum()),
              "label_counts": {lab: int(np.sum(truth["failed"] == lab)) for lab in LABELS},
              "detectors": {}}
    from damperwatch._forkmap import forked_map, use_fork, workers_for

    forked = use_fork(n_jobs)
    for name, det in named.items():
        batches = zip(bounds, _batches(data, use[order], batch_size))
        if forked:  # the workers inherit the detector (see damperwatch._forkmap)
            parts = forked_map(_run_batch, ((batch, failed_sorted[b:b + batch_size])
                                            for b, batch in batches),
                               workers_for(n_jobs), shared=det)
        else:
            parts = Parallel(n_jobs=n_jobs)(
                delayed(_run_batch)(det, batch, failed_sorted[b:b + batch_size])
                for b, batch in batches)
        out = {key: np.concatenate([p[key] for p in parts])[inverse] for key in parts[0]
               if key != "seconds"}
        out["seconds"] = sum(p["seconds"] for p in parts)
        result["detectors"][name] = _metrics(out, truth, speeds)
    if output_dir is not None:
        write_evaluation(result, output_dir, overwrite=overwrite)
    return result


# Reporting ------------------------------------------------------------------------------


def write_evaluation(result: dict, output_dir: str | os.PathLike,
                     overwrite: bool = True) -> list[Path]:
    """Write ``evaluation.json``, ``confusion.png``, ``accuracy_vs_severity.png`` and
    ``accuracy_vs_speed.png`` into ``output_dir`` (created if missing), each atomically.

    Parameters
    ----------
    result : dict
        Result of :func:`evaluate` (JSON-compatible, one entry per detector under
        ``"detectors"``).
    output_dir : str or os.PathLike
        Folder to write into; created if missing.
    overwrite : bool
        Replace existing files; if False, an existing file is an error.

    Returns
    -------
    list of Path
        The files written.
    """
    from damperwatch.atomic import atomic_output, check_writable
    from damperwatch.detectors import plots

    folder = Path(output_dir)
    if folder.exists() and not folder.is_dir():
        raise ParameterError(f"output folder {str(folder)!r} is a file; give a folder")
    folder.mkdir(parents=True, exist_ok=True)
    targets = {
        "evaluation.json": None,
        "confusion.png": plots.plot_confusion,
        "accuracy_vs_severity.png": plots.plot_accuracy_vs_severity,
        "accuracy_vs_speed.png": plots.plot_accuracy_vs_speed,
    }
    for name in targets:
        check_writable(folder / name, overwrite)
    written = []
    for name, plot in targets.items():
        with atomic_output(folder / name, overwrite) as tmp:
            if plot is None:
                tmp.write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
            else:
                plot(result, tmp)
        written.append(folder / name)
    return written


def _pct(value) -> str:
    return "   -  " if value is None else f"{100 * value:5.1f}%"


def format_report(result: dict) -> str:
    """A short text report of an :func:`evaluate` result.

    Parameters
    ----------
    result : dict
        Result of :func:`evaluate` (JSON-compatible, one entry per detector under
        ``"detectors"``).
    """
    lines = [f"{result['n_records']} records ("
             + ", ".join(f"{k} {v}" for k, v in result["label_counts"].items()) + ")"]
    if result.get("n_excluded"):
        lines[0] += f"; {result['n_excluded']} with two failed dampers left out"
    names = list(result["detectors"])
    width = max(12, *(len(n) for n in names))
    lines.append(f"{'':34s}" + "".join(f"{n:>{width}s}" for n in names) + "   target")
    rows = [("accuracy (all records)", lambda m: _pct(m["accuracy"]), ""),
            ("right damper (failed records)", lambda m: _pct(m["isolation_accuracy"]), "")]
    for key, bound_text in (("isolation_le_0.4", ">= 99%"), ("isolation_0.6", ">= 95%"),
                            ("isolation_0.8", ">= 80%")):
        rows.append((result["detectors"][names[0]]["targets"][key]["description"]
                     .replace("right damper", "  right damper"),
                     lambda m, k=key: _pct(m["targets"][k]["value"]), bound_text))
    rows.append(("false alarms (healthy)", lambda m: _pct(m["targets"]["false_alarm_rate"]
                                                          ["value"]), "<= 1%"))
    rows.append(("severity MAE (fraction of c_b)",
                 lambda m: "   -  " if m["targets"]["severity_mae"]["value"] is None
                 else f"{m['targets']['severity_mae']['value']:6.3f}", "<= 0.1"))
    rows.append(("time per record [ms]", lambda m: f"{1e3 * m['seconds_per_record']:6.1f}", ""))
    for label, fmt, target in rows:
        lines.append(f"{label:34s}" + "".join(f"{fmt(result['detectors'][n]):>{width}s}"
                                              for n in names) + f"   {target}")
    lo, hi = result["detectors"][names[0]]["target_speeds_kmh"]
    lines.append(f"(targets at {lo:g}-{hi:g} km/h)")
    return "\n".join(lines)
