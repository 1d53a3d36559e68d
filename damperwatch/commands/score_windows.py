"""``damperwatch score --window M``: a long record scored window by window, then as a whole.

The file is read in blocks (:func:`~damperwatch.datasets.csvstream.iter_windows`),
so memory stays bounded whatever its length.  The whole-file verdict pools the
windows' class scores as a sample-weighted geometric mean (a log-linear opinion
pool): ``log P_c = sum_i (n_i / N) log p_ic + const``, with ``n_i`` the analysed
samples of window i.  For the Kalman bank, whose class scores are a softmax of
log-likelihoods per sample, this is exactly the whole record's score with the
nuisance profiled per window.  The whole file's remaining fraction is the
sample-weighted mean of the windows' estimates for the damper it names.
"""

from __future__ import annotations

import json
import sys

import numpy as np

__all__ = ["pool_windows", "score_windows"]


def pool_windows(scores: np.ndarray, weights: np.ndarray, threshold: float
                 ) -> tuple[str, np.ndarray]:
    """Pooled class scores of several windows and the label they give.

    Parameters
    ----------
    scores : ndarray, shape (n_windows, 5)
        Class scores over ``LABELS`` per window (rows sum to 1).
    weights : ndarray, shape (n_windows,)
        Analysed samples per window.
    threshold : float
        Fault score ``1 - P(none)`` above which the best damper is declared failed.

    Returns
    -------
    label : str
        "none" or the damper.
    pooled : ndarray, shape (5,)
        Pooled class scores (sum to 1).
    """
    from damperwatch.detectors.base import FAULT_LABELS

    w = np.asarray(weights, dtype=float) / np.sum(weights)
    log = w @ np.log(np.clip(np.asarray(scores, dtype=float), 1e-300, None))
    pooled = np.exp(log - log.max())
    pooled /= pooled.sum()
    label = FAULT_LABELS[int(np.argmax(pooled[1:]))] if 1 - pooled[0] >= threshold else "none"
    return label, pooled


def _with_run_in(windows, seconds: float):
    """The windows, each after the first with the last ``seconds`` of the one before
    prepended as its lead-in: a filter then starts on data the statistics leave out
    (the Kalman bank's ``FILTER_RUN_IN_S``), and no window loses its own first seconds."""
    import dataclasses

    prev = None
    for win in windows:
        rec = win.record
        if prev is not None and rec.analysis_start == 0.0:
            k = min(prev.n_samples, round(seconds * rec.fs))
            trace = None
            if rec.speed_trace is not None and prev.speed_trace is not None:
                trace = np.concatenate([prev.speed_trace[-k:], rec.speed_trace])
            elif rec.speed_trace is not None or prev.speed_trace is not None:
                k = 0  # one logged, one constant: keep the window as read
            if k:
                rec = dataclasses.replace(
                    rec, accelerations=np.concatenate([prev.accelerations[:, -k:],
                                                       rec.accelerations], axis=1),
                    analysis_start=k / rec.fs, speed_trace=trace)
        prev = win.record
        yield win, rec


def _file_windows(detector, path: str, window_m: float, options: dict, as_json: bool, out):
    from damperwatch.commands.score import format_detection
    from damperwatch.datasets.csvstream import iter_windows
    from damperwatch.detectors.base import LABELS
    from damperwatch.detectors.kalman import FILTER_RUN_IN_S

    required = tuple(getattr(detector, "points_", ()) or getattr(detector, "points", ()))
    scores, weights, labels, fractions, spans = [], [], [], [], []
    for win, record in _with_run_in(iter_windows(path, window_m, required=required or None,
                                                 **options), FILTER_RUN_IN_S):
        det = detector.detect([record])[0].to_dict()
        span = {"window": win.index, "start_s": win.start_s, "end_s": win.end_s,
                "start_m": win.start_m, "end_m": win.end_m,
                "speed_kmh": float(win.record.speed_kmh)}
        scores.append([det["scores"][lab] for lab in LABELS])
        weights.append(record.analysed().shape[1])
        labels.append(det["damper"])
        fractions.append(det["remaining_fraction"])
        spans.append((win.start_s, win.end_s, win.start_m, win.end_m))
        if as_json:
            print(json.dumps({"file": path, **span, **det}), file=out)
        else:
            print(format_detection(f"{path} [{win.start_m:.0f}-{win.end_m:.0f} m, "
                                   f"{win.start_s:.1f}-{win.end_s:.1f} s]", det), file=out)
    label, pooled = pool_windows(np.array(scores), np.array(weights),
                                 detector.decision_threshold())
    w = np.array(weights, dtype=float)
    if label == "none":
        remaining = 1.0
    else:
        # Windows that named another damper are asked about this one (a second pass).
        frac = np.array(fractions)
        other = [i for i, lab in enumerate(labels) if lab != label]
        if other:
            for win, record in _with_run_in(iter_windows(path, window_m,
                                                         required=required or None,
                                                         **options), FILTER_RUN_IN_S):
                if win.index in other:
                    frac[win.index] = float(detector.remaining_fraction([record], [label])[0])
        remaining = float(np.sum(w * frac) / w.sum())
    whole = {"damper": label, "remaining_fraction": remaining,
             "fault_score": float(1 - pooled[0]),
             "scores": dict(zip(LABELS, pooled.tolist())), "detector": detector.name}
    span = {"window": "all", "start_s": spans[0][0], "end_s": spans[-1][1],
            "start_m": spans[0][2], "end_m": spans[-1][3], "n_windows": len(spans)}
    if as_json:
        print(json.dumps({"file": path, **span, **whole}), file=out)
    else:
        print(format_detection(f"{path} [whole file, {len(spans)} windows]", whole), file=out)


def score_windows(detector, files: list[str], window_m: float, options: dict,
                  as_json: bool = False, out=None, err=None) -> int:
    """Score each file window by window, then as a whole; a bad file is reported.

    Parameters
    ----------
    detector : DamperDetector
        A fitted detector.
    files : list of str
        CSV files.
    window_m : float
        Window length [m].
    options : dict
        ``read_csv`` keyword arguments (``score.read_options``).
    as_json : bool
        One JSON object per line: file, window, start_s, end_s, start_m, end_m,
        speed_kmh and the verdict; the last line of a file has ``"window": "all"``.
    out, err : file-like, optional
        Where verdicts and errors go (stdout, stderr).

    Returns
    -------
    int
        Number of files that could not be scored.
    """
    from damperwatch.exceptions import DamperwatchError, ParameterError

    out = out or sys.stdout
    err = err or sys.stderr
    if not (np.isfinite(window_m) and window_m > 0):
        raise ParameterError(f"--window must be > 0 m, got {window_m:g}")
    failures = 0
    for path in files:
        try:
            _file_windows(detector, path, window_m, options, as_json, out)
        except (DamperwatchError, OSError) as exc:
            failures += 1
            message = str(exc) if isinstance(exc, DamperwatchError) else \
                f"{exc.strerror or exc} {exc.filename or ''}".rstrip()
            print(f"damperwatch score: error: {path}: {message}", file=err)
            if as_json:
                print(json.dumps({"file": path, "error": message}), file=out)
    return failures
