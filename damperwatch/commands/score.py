"""``damperwatch score``: which damper failed, from recorded accelerations in CSV files."""

from __future__ import annotations

import argparse
import json
import math
import sys

__all__ = ["format_detection", "register", "run", "score_files", "scoring_detector"]


def register(subparsers) -> None:
    """Add the ``score`` parser."""
    p = subparsers.add_parser(
        "score", help="find the failed damper in recorded-acceleration CSV files",
        description="Score CSV files of frame accelerations (time_s,B,B11,B12,B21,B22 or any "
                    "subset; m/s^2 or g): for each file, the failed damper (none, 11, 12, 21, "
                    "22), its remaining damping as a fraction of c_b and the per-class scores.  "
                    "Works with no model file on the model-based rms detector.  A file that "
                    "cannot be scored is reported and the others are still scored; the exit "
                    "code is then 2.")
    p.add_argument("files", nargs="+", metavar="FILE.csv")
    p.add_argument("--speed", type=float, required=True, metavar="KMH",
                   help="running speed in km/h during the record")
    p.add_argument("--detector", choices=["rms", "kalman", "classifier"],
                   help="detector (default rms, or the one in --model)")
    p.add_argument("--model", metavar="MODEL", help="trained model file from damperwatch train")
    p.add_argument("--points", metavar="P1,P2",
                   help="measured points the detector uses, e.g. B21,B22 (default: the "
                        "detector's own)")
    p.add_argument("--fs", type=float, metavar="HZ",
                   help="sampling rate, if the files have no time_s column")
    p.add_argument("--units", choices=["m/s2", "g"], default="m/s2",
                   help="unit of the acceleration columns (default m/s2)")
    p.add_argument("--skip", type=float, default=0.0, metavar="S",
                   help="seconds at the start of each record to leave out (lead-in; default 0)")
    p.add_argument("--json", action="store_true",
                   help="one JSON object per file and line: file, damper, remaining_fraction, "
                        "fault_score, scores, detector (or file, error)")
    p.add_argument("--history", metavar="DB.sqlite",
                   help="append each scored file to this monitoring history (SQLite; created "
                        "if missing; see damperwatch trend)")
    p.add_argument("--vehicle-id", metavar="ID", help="vehicle the files were recorded on "
                   "(needed with --history)")
    p.add_argument("--time", metavar="ISO-8601", help="start time of the runs for --history "
                   "(default: each file's '# start_time:' line, else its modification time)")
    p.set_defaults(run=run)


def scoring_detector(name: str | None, model: str | None, points: tuple[str, ...] | None):
    """The fitted detector to score with.

    Parameters
    ----------
    name : str or None
        Detector name; default the model's, or ``DEFAULT_DETECTOR`` (rms).
    model : str or None
        Model file (skops) from ``damperwatch train``.
    points : tuple of str or None
        Points to use; with a model they must be the model's.

    Raises
    ------
    ParameterError, ModelFileError
    """
    from damperwatch.detectors.persistence import load_detector
    from damperwatch.detectors.registry import DEFAULT_DETECTOR, make_detector
    from damperwatch.exceptions import ParameterError

    if model is not None:
        detector = load_detector(model)
        if name is not None and name != detector.name:
            raise ParameterError(f"model file {model!r} holds a {detector.name} detector, not "
                                 f"{name}; drop --detector or give a {name} model")
        trained = tuple(getattr(detector, "points_", ()) or getattr(detector, "points", ()))
        if points is not None and tuple(points) != trained:
            raise ParameterError(f"the model in {model!r} was trained on points "
                                 f"{','.join(trained)}, not {','.join(points)}; drop --points "
                                 "or train a model on those points")
        return detector
    name = name or DEFAULT_DETECTOR
    if name == "classifier":
        raise ParameterError("the classifier needs a trained model: pass --model MODEL (make "
                             "one with damperwatch train), or use --detector rms or kalman")
    params = {} if points is None else {"points": tuple(points)}
    return make_detector(name, **params).fit(None)


def format_detection(path: str, det: dict) -> str:
    """One line of text for a file's verdict (``Detection.to_dict()`` form)."""
    scores = ", ".join(f"{k} {v:.2f}" for k, v in det["scores"].items())
    if det["damper"] == "none":
        verdict = "no failed damper"
    else:
        verdict = (f"damper {det['damper']} failed, {det['remaining_fraction']:.2f} of c_b "
                   "left")
    return (f"{path}: {verdict} (fault score {det['fault_score']:.2f}; scores {scores}) "
            f"[{det['detector']}]")


def score_files(detector, files: list[str], speed_kmh: float, fs: float | None = None,
                units: str = "m/s2", skip: float = 0.0, as_json: bool = False,
                out=None, err=None, history=None) -> int:
    """Score each file, print its verdict; a bad file is reported and skipped.

    ``history``: a :class:`~damperwatch.monitoring.record.HistoryWriter` (entered)
    that each scored file is appended to.

    Returns
    -------
    int
        Number of files that could not be scored.
    """
    from damperwatch.datasets.csvio import read_csv
    from damperwatch.exceptions import DamperwatchError

    out = out or sys.stdout
    err = err or sys.stderr
    required = tuple(getattr(detector, "points_", ()) or getattr(detector, "points", ()))
    failures = 0
    for path in files:
        try:
            record = read_csv(path, fs=fs, units=units, speed_kmh=speed_kmh,
                              required=required or None, analysis_start=skip)
            result = detector.detect([record])[0].to_dict()
            if history is not None:
                history.add(path, record)
        except (DamperwatchError, OSError) as exc:
            failures += 1
            message = str(exc) if isinstance(exc, DamperwatchError) else \
                f"{exc.strerror or exc} {exc.filename or ''}".rstrip()
            print(f"damperwatch score: error: {path}: {message}", file=err)
            if as_json:
                print(json.dumps({"file": path, "error": message}), file=out)
            continue
        if as_json:
            print(json.dumps({"file": path, **result}), file=out)
        else:
            print(format_detection(path, result), file=out)
    return failures


def run(args: argparse.Namespace) -> int:
    """Score every file; exit 2 if any could not be scored."""
    from damperwatch.commands.train import split_points
    from damperwatch.exceptions import ParameterError

    if not (math.isfinite(args.speed) and 0 < args.speed <= 500):
        raise ParameterError(f"--speed must be in (0, 500] km/h, got {args.speed:g}")
    if not (math.isfinite(args.skip) and args.skip >= 0):
        raise ParameterError(f"--skip must be >= 0 s, got {args.skip:g}")
    detector = scoring_detector(args.detector, args.model, split_points(args.points))
    import contextlib

    from damperwatch.monitoring.record import HistoryWriter

    if args.history is None and (args.vehicle_id is not None or args.time is not None):
        raise ParameterError("--vehicle-id and --time go with --history DB.sqlite")
    with contextlib.ExitStack() as stack:
        history = None if args.history is None else stack.enter_context(HistoryWriter(
            args.history, args.vehicle_id, detector, model=args.model, time=args.time))
        failures = score_files(detector, args.files, args.speed, fs=args.fs, units=args.units,
                               skip=args.skip, as_json=args.json, history=history)
    if failures:
        print(f"damperwatch score: {failures} of {len(args.files)} file(s) could not be scored",
              file=sys.stderr)
        return 2
    return 0
