"""``damperwatch score``: which damper failed, from recorded accelerations in CSV files."""

from __future__ import annotations

import argparse
import json
import math
import sys

__all__ = ["SPEED_WARNING", "add_recording_arguments", "format_detection", "parse_columns",
           "read_options", "register", "resolve_speed", "run", "score_files",
           "scoring_detector"]


def parse_columns(text: str) -> dict[str, str | None]:
    """``"acc_fl=B11,acc_fr=B12,t=time_s,temp=none"`` -> ``{"acc_fl": "B11", ..., "temp": None}``.

    Parameters
    ----------
    text : str
        Comma-separated ``FILE_NAME=TARGET`` pairs; a target is a point (B, B11,
        B12, B21, B22), ``time_s``, ``speed_kmh``, or ``none`` (ignore the column).
    """
    from damperwatch.datasets.csvio import SPEED_COLUMN, TIME_COLUMN
    from damperwatch.simulators.dofs import POINTS

    targets = (*POINTS, TIME_COLUMN, SPEED_COLUMN)
    out: dict[str, str | None] = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        name, sep, target = (x.strip() for x in item.partition("="))
        if not sep or not name:
            raise argparse.ArgumentTypeError(
                f"expected NAME=TARGET pairs such as acc_fl=B11,acc_fr=B12, got {item!r}")
        if target.lower() == "none":
            out[name] = None
        elif target in targets:
            out[name] = target
        else:
            raise argparse.ArgumentTypeError(
                f"{item!r}: the target must be one of {', '.join(targets)} or none")
    if not out:
        raise argparse.ArgumentTypeError("--columns needs NAME=TARGET pairs, e.g. acc_fl=B11")
    return out


def add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    """How to read the CSV files: speed, rate, units, column names, mean, lead-in.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser.
    """
    g = parser.add_argument_group("reading the files")
    g.add_argument("--speed", type=float, metavar="KMH",
                   help="running speed in km/h, for files without a speed_kmh column or a "
                        "'# speed_kmh:' line (those use their own).  Optional for whole-file "
                        "scoring: without it the speed is estimated from the front-rear delay "
                        "(needs a front and a rear point; not with --window); a given speed "
                        "is checked against that estimate")
    g.add_argument("--fs", type=float, metavar="HZ",
                   help="sampling rate, if the files have no time_s column")
    g.add_argument("--units", choices=["m/s2", "g"], default="m/s2",
                   help="unit of the acceleration columns (default m/s2)")
    g.add_argument("--columns", type=parse_columns, action="append", default=[],
                   metavar="NAME=TARGET,...",
                   help="map the files' column names: acc_fl=B11,acc_fr=B12,t=time_s,"
                        "v=speed_kmh,temp=none (none: ignore the column)")
    g.add_argument("--time-column", metavar="NAME",
                   help="name of the time column in s (default time_s)")
    g.add_argument("--remove-mean", action="store_true",
                   help="subtract each channel's mean (gravity, sensor offsets)")
    g.add_argument("--skip", type=float, default=None, metavar="S",
                   help="seconds at the start of each record to leave out (lead-in; default "
                        "the file's '# analysis_start_s:' line, else 0; the kalman "
                        "detector leaves out at least its filters' first 2 s)")


def read_options(args: argparse.Namespace) -> dict:
    """Keyword arguments of ``read_csv`` from :func:`add_recording_arguments`' options.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Raises
    ------
    ParameterError
        An out-of-range ``--speed``, ``--fs`` or ``--skip``.
    """
    from damperwatch.exceptions import ParameterError

    if args.speed is not None and not (math.isfinite(args.speed) and 0 < args.speed <= 500):
        raise ParameterError(f"--speed must be in (0, 500] km/h, got {args.speed:g}")
    if args.fs is not None and not (math.isfinite(args.fs) and args.fs > 0):
        raise ParameterError(f"--fs must be > 0 Hz, got {args.fs:g}")
    if args.skip is not None and not (math.isfinite(args.skip) and args.skip >= 0):
        raise ParameterError(f"--skip must be >= 0 s, got {args.skip:g}")
    columns: dict = {}
    for mapping in args.columns:
        columns.update(mapping)
    return {"speed_kmh": args.speed, "fs": args.fs, "units": args.units,
            "columns": columns or None, "time_column": args.time_column,
            "remove_mean": args.remove_mean, "analysis_start": args.skip}


def check_speed(record, path: str) -> None:
    """A record must have a speed: a column, a metadata line or ``--speed``.

    Parameters
    ----------
    record : Record
        The record read.
    path : str
        Its file, for the message.

    Raises
    ------
    InputDataError
        Naming both ways to give it.
    """
    from damperwatch.exceptions import InputDataError

    if record.speed_kmh is None:
        raise InputDataError(
            f"{path} has no speed: give --speed KMH, or log it in a speed_kmh column "
            "(--columns NAME=speed_kmh maps another name)")


#: Relative difference between the given and the estimated speed above which ``score`` warns.
SPEED_WARNING = 0.03


def resolve_speed(record, path: str, params=None, dampers: dict | None = None):
    """The record with a running speed, and what the record itself says of it.

    A record with no speed (no column, no ``# speed_kmh:`` line, no ``--speed``)
    gets the speed estimated from the front-rear delay ``2 a_b / V``
    (:func:`~damperwatch.detectors.speed.estimate_speed`, 20-250 km/h).  A
    constant given speed is kept (the Kalman bank profiles the delay within
    +/-5 % itself) and checked against the estimate (refined within +/-5 % of
    it, else searched over the whole range); a logged speed trace is used as it is.

    Parameters
    ----------
    record : Record
        The record read.
    path : str
        Its file, for the messages.
    params : BogieParameters, optional
        The bogie (its half wheelbase ``a_b`` sets the delay); Table 1 by default.
    dampers : dict of str to float, optional
        Remaining damping by corner (e.g. a verdict's ``{"21": 0.4}``): the
        estimate uses this bogie's inverse filters (``estimate_speed(dampers=)``).

    Returns
    -------
    record : Record
        With ``speed_kmh`` set; ``metadata["speed_source"]`` says where it came from.
    info : dict
        ``speed_estimate_kmh`` and ``speed_uncertainty_kmh`` when the data gave
        one; ``speed_warning`` when it differs from the given speed by more than
        ``SPEED_WARNING``.

    Raises
    ------
    InputDataError
        No speed given and the record cannot tell it (only front or only rear points).
    """
    import contextlib
    import dataclasses

    from damperwatch.detectors.speed import estimate_speed
    from damperwatch.exceptions import InputDataError

    info: dict = {}
    if record.speed_trace is not None:
        return record, info
    given = record.speed_kmh
    try:
        est = estimate_speed(record, given, params=params, dampers=dampers)
    except InputDataError as exc:
        if given is not None:
            return record, info
        raise InputDataError(
            f"{path} has no speed and the record cannot tell it ({exc}); give --speed KMH, "
            "or log it in a speed_kmh column (--columns NAME=speed_kmh maps another name)"
        ) from None
    if given is not None and not est.from_data:
        # The delay lies outside +/-5 % of the given speed (or the record cannot tell
        # it): search the whole range.
        with contextlib.suppress(InputDataError):
            est = estimate_speed(record, None, params=params, dampers=dampers)
    if est.from_data:
        info = {"speed_estimate_kmh": float(est.speed_kmh),
                "speed_uncertainty_kmh": float(est.uncertainty_kmh)}
    if given is None:
        if not est.from_data:
            raise InputDataError(f"{path} has no speed and the record cannot tell it "
                                 f"({est.reason}); give --speed KMH")
        meta = {**record.metadata, "speed_source": "estimated from the front-rear delay"}
        return dataclasses.replace(record, speed_kmh=float(est.speed_kmh), metadata=meta), info
    # Only a difference the estimate itself resolves: a failed damper biases it (docs).
    if (est.from_data and abs(est.speed_kmh / given - 1.0) > SPEED_WARNING
            and abs(est.speed_kmh - given) > est.uncertainty_kmh):
        info["speed_warning"] = (
            f"the record's front-rear delay gives {est.speed_kmh:.1f} km/h "
            f"(+/-{est.uncertainty_kmh:.1f}), {100 * (est.speed_kmh / given - 1):+.1f} % off "
            f"the given {given:.1f} km/h; check the speed")
    return record, info


def register(subparsers) -> None:
    """Add the ``score`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    from damperwatch.commands._common import ListAction
    from damperwatch.detectors.registry import detector_names
    from damperwatch.simulators.dofs import POINTS

    p = subparsers.add_parser(
        "score", help="find the failed damper in recorded-acceleration CSV files",
        description="Score CSV files of frame accelerations (time_s,B,B11,B12,B21,B22 or any "
                    "subset; m/s^2 or g): for each file, the failed damper (none, 11, 12, 21, "
                    "22), its remaining damping as a fraction of c_b and the per-class scores.  "
                    "Works with no model file on the model-based kalman detector (the "
                    "default); without --speed the speed comes from the record's "
                    "front-rear delay.  A file that cannot be scored is reported and the "
                    "others are still scored; the exit code is then 2.")
    p.add_argument("files", nargs="+", metavar="FILE.csv")
    p.add_argument("--detector", choices=detector_names(),
                   help="detector (default kalman, or the one in --model)")
    p.add_argument("--model", metavar="MODEL", help="trained model file from damperwatch train")
    p.add_argument("--points", action=ListAction, vocabulary=POINTS, metavar="POINT",
                   help="measured points the detector uses, e.g. B21 B22 or B21,B22 "
                        "(default: the detector's own); the kalman detector takes the "
                        "decision margin set for those points")
    add_recording_arguments(p)
    p.add_argument("--json", action="store_true",
                   help="one JSON object per file and line: file, damper, remaining_fraction, "
                        "fault_score, scores, detector, speed_kmh (the speed used), "
                        "speed_source, speed_estimate_kmh, speed_uncertainty_kmh and "
                        "speed_warning when the record gives its speed (or file, error)")
    from damperwatch.commands.vehicle import add_vehicle_argument

    add_vehicle_argument(p)
    _add_scale_arguments(p)
    p.add_argument("--history", metavar="DB.sqlite",
                   help="append each scored file to this monitoring history (SQLite; created "
                        "if missing; see damperwatch trend)")
    p.add_argument("--vehicle-id", metavar="ID", help="vehicle the files were recorded on, "
                   "for --history (default: each file's '# vehicle_id:' line)")
    p.add_argument("--time", metavar="ISO-8601", help="start time of the runs for --history "
                   "(default: each file's '# start_time:' line, else its modification time)")
    p.set_defaults(run=run)


def _add_scale_arguments(p: argparse.ArgumentParser) -> None:
    """Long records (``--window``) and many files (``--jobs``, ``--dask``)."""
    p.add_argument("--window", type=float, metavar="M",
                   help="also score each window of M metres (read in chunks: memory stays "
                        "bounded for hours of record); one line per window with its start "
                        "and end in s and m, then the whole file")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="files scored in parallel (worker processes; -1 = all cores; "
                        "default 1); output in the order given")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="score the files on this Dask scheduler (pip install "
                        "'damperwatch[distributed]')")


def scoring_detector(name: str | None, model: str | None, points: tuple[str, ...] | None,
                     params=None):
    """The fitted detector to score with.

    Parameters
    ----------
    name : str or None
        Detector name; default the model's, or ``DEFAULT_DETECTOR`` (kalman).
    model : str or None
        Model file (skops) from ``damperwatch train``.
    points : tuple of str or None
        Points to use; with a model they must be the model's.
    params : BogieParameters or None
        The bogie (``--vehicle``); Table 1 by default.  A model file keeps its
        own vehicle: with a model, ``params`` must be the model's.

    Raises
    ------
    ParameterError, ModelFileError
    """
    from damperwatch.detectors.persistence import load_detector
    from damperwatch.detectors.registry import (
        DEFAULT_DETECTOR,
        check_fitted_without_data,
        make_detector,
    )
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
        _check_model_vehicle(detector, model, params)
        return detector
    name = name or DEFAULT_DETECTOR
    check_fitted_without_data(name)
    kwargs = {} if points is None else {"points": tuple(points)}
    if params is not None:
        if name == "classifier":
            raise ParameterError("--vehicle sets the model of the rms and kalman detectors")
        kwargs["params"] = params
    return make_detector(name, **kwargs).fit(None)


def _check_model_vehicle(detector, model: str, params) -> None:
    """A model file keeps its vehicle: ``--vehicle`` may only repeat it."""
    from damperwatch.exceptions import ParameterError
    from damperwatch.simulators.parameters import BogieParameters

    if params is None:
        return
    own = getattr(detector, "params", None) or BogieParameters()
    if own != params:
        changed = [k for k, v in params.to_dict().items() if own.to_dict()[k] != v]
        raise ParameterError(
            f"the model in {model!r} was made for another bogie ({', '.join(changed)} differ "
            "from --vehicle); a model keeps its vehicle: drop --vehicle, or calibrate a "
            "model for this one (damperwatch calibrate --vehicle FILE.toml)")


def format_detection(path: str, det: dict) -> str:
    """One line of text for a file's verdict.

    Parameters
    ----------
    path : str
        The file scored.
    det : dict
        Its verdict, ``Detection.to_dict()``.
    """
    scores = ", ".join(f"{k} {v:.2f}" for k, v in det["scores"].items())
    if det["damper"] == "none":
        verdict = "no failed damper"
    else:
        verdict = (f"damper {det['damper']} failed, {det['remaining_fraction']:.2f} of c_b "
                   "left")
    return (f"{path}: {verdict} (fault score {det['fault_score']:.2f}; scores {scores}) "
            f"[{det['detector']}]")


def _score_one(detector, path: str, options: dict, history: tuple = (False, None)) -> dict:
    """One file's verdict as a JSON-ready dict, or ``{"file", "error"}``.

    ``history = (True, time)`` adds the file's monitoring-history row under "history".
    """
    from damperwatch.datasets.csvio import read_csv
    from damperwatch.exceptions import DamperwatchError

    required = tuple(getattr(detector, "points_", ()) or getattr(detector, "points", ()))
    try:
        record = read_csv(path, required=required or None, **options)
        scored, speed_info = resolve_speed(record, path, getattr(detector, "params", None))
        result = detector.detect([scored])[0].to_dict()
        record, result, speed_info = _fault_aware_speed(detector, record, scored, result,
                                                        speed_info, path)
        if history[0]:
            from damperwatch.monitoring.record import history_payload

            result["history"] = history_payload(detector, path, record, history[1])
    except (DamperwatchError, OSError) as exc:
        message = str(exc) if isinstance(exc, DamperwatchError) else \
            f"{exc.strerror or exc} {exc.filename or ''}".rstrip()
        return {"file": path, "error": message}
    return {"file": path, **result, "speed_kmh": float(record.speed_kmh),
            "speed_source": record.metadata.get("speed_source"), **speed_info}


#: A speed estimated from the delay that the verdict's own bogie moves by more than
#: this: the record (if it came with no speed) is scored again at the moved speed.
RESCORE = 0.01
#: Most times a record with no speed is scored again (each at the speed its last
#: verdict's bogie gives).
MAX_RESCORES = 3


def _fault_aware_speed(detector, record, scored, result: dict, info: dict, path: str):
    """Check the speed again with the failed damper the verdict found.

    The front-rear delay is read through the frame's inverse filters, which assume
    four equal corners; a failed damper biases it (up to 18 % at 0 of c_b).  With
    the verdict's damper and remaining fraction the filters are those of the failed
    bogie, so the speed warning does not fire on a correct speed because a damper
    failed.  A record whose speed came from the delay is scored again at the new
    speed while it moves by more than :data:`RESCORE` (at most
    :data:`MAX_RESCORES` times: the verdict's severity, read at a speed far off,
    is itself off).

    Returns
    -------
    scored : Record
        The record as scored (speed set).
    result : dict
        The verdict (again, if the record was scored again).
    info : dict
        The speed information, from the failed bogie's filters when a damper failed
        (``speed_filters`` says which).
    """
    from damperwatch.exceptions import InputDataError
    from damperwatch.simulators.dofs import CORNERS

    if record.speed_trace is not None or not info.get("speed_estimate_kmh"):
        return scored, result, info
    rescores = 0
    while result["damper"] in CORNERS:
        fault = {result["damper"]: min(max(float(result["remaining_fraction"]), 0.0), 1.0)}
        try:
            again, new_info = resolve_speed(record, path, getattr(detector, "params", None),
                                            dampers=fault)
        except InputDataError:
            break
        if not new_info.get("speed_estimate_kmh"):
            break
        new_info["speed_filters"] = (f"damper {result['damper']} at "
                                     f"{fault[result['damper']]:.2f} of c_b (the verdict)")
        if record.speed_kmh is not None:  # a given speed: kept, only checked
            return scored, result, new_info
        if abs(again.speed_kmh / scored.speed_kmh - 1.0) <= RESCORE:
            return again, result, new_info
        if rescores == MAX_RESCORES:  # not settled: the speed the verdict was found at
            break
        scored, info, rescores = again, new_info, rescores + 1
        result = detector.detect([scored])[0].to_dict()
    return scored, result, info


def score_files(detector, files: list[str], speed_kmh: float | None = None,
                fs: float | None = None, units: str = "m/s2", skip: float | None = None,
                as_json: bool = False, out=None, err=None, options: dict | None = None,
                jobs: int = 1, dask: str | None = None, history=None) -> int:
    """Score each file, print its verdict in the order given; a bad file is reported.

    Parameters
    ----------
    detector : DamperDetector
        A fitted detector.
    files : list of str
        CSV files.
    speed_kmh, fs, units, skip
        Shorthands for the ``read_csv`` options (``skip`` is ``analysis_start``),
        used when ``options`` is None.
    as_json : bool
        One JSON object per line instead of text.
    out, err : file-like, optional
        Where verdicts and errors go (stdout, stderr).
    options : dict, optional
        ``read_csv`` keyword arguments (:func:`read_options`).
    jobs : int
        Files scored in parallel by worker processes (-1: all cores; forked
        from this one on Linux, joblib's otherwise); the output order is the
        order of ``files`` whatever the workers.
    dask : str, optional
        Address of a Dask scheduler to score on instead (``joblib``'s dask backend).
    history : HistoryWriter, optional
        An entered :class:`~damperwatch.monitoring.record.HistoryWriter` each
        scored file is appended to (a file it cannot take counts as failed).

    Returns
    -------
    int
        Number of files that could not be scored.
    """
    from damperwatch.exceptions import DamperwatchError

    out = out or sys.stdout
    err = err or sys.stderr
    if options is None:
        options = {"speed_kmh": speed_kmh, "fs": fs, "units": units, "analysis_start": skip}
    results = _map_files(detector, files, options, jobs, dask,
                         (history is not None, getattr(history, "time", None)))
    failures = 0
    for result in results:
        payload = result.pop("history", None)
        if history is not None and payload is not None:
            try:
                history.append(payload)
            except DamperwatchError as exc:
                result = {"file": result["file"], "error": f"history: {exc}"}
        if "error" in result:
            failures += 1
            print(f"damperwatch score: error: {result['file']}: {result['error']}", file=err)
            if as_json:
                print(json.dumps(result), file=out)
            continue
        if "speed_warning" in result:
            print(f"damperwatch score: warning: {result['file']}: {result['speed_warning']}",
                  file=err)
        if as_json:
            print(json.dumps(result), file=out)
        else:
            print(format_detection(result["file"], result), file=out)
    return failures


def _map_files(detector, files: list[str], options: dict, jobs: int, dask: str | None,
               history: tuple = (False, None)) -> list[dict]:
    """``_score_one`` over the files: serially, in forked workers, joblib's, or on Dask."""
    from damperwatch.exceptions import ParameterError

    if jobs == 0:
        raise ParameterError("--jobs must be a non-zero integer (-1 = all cores)")
    if dask is None and (jobs == 1 or len(files) == 1):
        return [_score_one(detector, path, options, history) for path in files]
    from damperwatch._forkmap import forked_map, use_fork, workers_for

    if dask is None and use_fork(jobs):  # the workers inherit the detector
        return forked_map(_score_one, ((path, options, history) for path in files),
                          min(workers_for(jobs), len(files)), shared=detector)
    import joblib

    tasks = (joblib.delayed(_score_one)(detector, path, options, history) for path in files)
    if dask is None:
        return joblib.Parallel(n_jobs=jobs)(tasks)
    try:
        from distributed import Client
    except ImportError:
        raise ParameterError("--dask needs dask.distributed: "
                             "pip install 'damperwatch[distributed]'") from None
    try:
        client = Client(dask, timeout="10s")
    except OSError as exc:
        raise ParameterError(f"cannot reach the Dask scheduler {dask}: {exc}") from None
    try:
        with joblib.parallel_config(backend="dask"):
            return joblib.Parallel()(tasks)
    finally:
        client.close()


def run(args: argparse.Namespace) -> int:
    """Score every file; exit 2 if any could not be scored.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    from damperwatch.commands.train import split_points
    from damperwatch.commands.vehicle import vehicle_from_args

    options = read_options(args)
    detector = scoring_detector(args.detector, args.model, split_points(args.points),
                                vehicle_from_args(args))
    import contextlib

    from damperwatch.exceptions import ParameterError
    from damperwatch.monitoring.record import HistoryWriter

    if args.history is None and (args.vehicle_id is not None or args.time is not None):
        raise ParameterError("--vehicle-id and --time go with --history DB.sqlite")
    if args.history is not None and args.window is not None:
        raise ParameterError("--history takes whole-file verdicts; drop --window")
    with contextlib.ExitStack() as stack:
        history = None if args.history is None else stack.enter_context(HistoryWriter(
            args.history, args.vehicle_id, detector, model=args.model, time=args.time))
        if args.window is not None:
            from damperwatch.commands.score_windows import score_windows

            failures = score_windows(detector, args.files, args.window, options, args.json)
        else:
            failures = score_files(detector, args.files, as_json=args.json, options=options,
                                   jobs=args.jobs, dask=args.dask, history=history)
    if failures:
        print(f"damperwatch score: {failures} of {len(args.files)} file(s) could not be scored",
              file=sys.stderr)
        return 2
    return 0
