"""``damperwatch train``: fit a detector on a dataset and save it as a skops model file."""

from __future__ import annotations

import argparse

__all__ = ["register", "run", "split_points"]


def split_points(text) -> tuple[str, ...] | None:
    """``"B21,B22"`` or ``["B21", "B22"]`` -> ``("B21", "B22")``; None stays None.

    Parameters
    ----------
    text : str, list of str or None
        Points as the command line gave them.
    """
    from damperwatch.commands._common import split_list

    if text is None:
        return None
    return tuple(split_list(text))


def register(subparsers) -> None:
    """Add the ``train`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    from damperwatch.commands._common import ListAction, nonnegative_int, positive_int, seed_type
    from damperwatch.detectors.registry import detector_names
    from damperwatch.simulators.dofs import POINTS

    p = subparsers.add_parser(
        "train", help="fit a detector on a dataset file and save it (skops)",
        description="Fit a detector on the records of a dataset written by damperwatch "
                    "generate and save it as a skops model file.  The classifier learns from "
                    "healthy and single-failure records (records with two failed dampers are "
                    "left out); rms and kalman are model-based and are calibrated on (or only "
                    "checked against) the healthy records.")
    p.add_argument("dataset", metavar="DATASET.h5")
    p.add_argument("--detector", choices=detector_names(), default="classifier",
                   help="detector to fit (default classifier)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL",
                   help="model file to write (e.g. model.skops)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing model file")
    p.add_argument("--points", action=ListAction, vocabulary=POINTS, metavar="POINT",
                   help="measured points the detector uses, e.g. B21 B22 or B21,B22 (default: "
                        "the detector's own)")
    p.add_argument("--model", choices=["hgb", "forest", "logistic"],
                   help="classifier family (default: the classifier's default)")
    p.add_argument("--max-healthy", type=positive_int, default=200, metavar="N",
                   help="rms/kalman: at most this many healthy records (default 200)")
    p.add_argument("--cv", type=nonnegative_int, default=0, metavar="FOLDS",
                   help="classifier: first print a cross-validation of the classifier "
                        "families that holds out track realisations and speeds")
    p.add_argument("--false-alarm-rate", type=_rate_or_none, default=0.01, metavar="RATE",
                   help="classifier: raise the decision threshold until at most this share "
                        "of the healthy training records, scored by models that never saw "
                        "their track, is called failed (default 0.01); 'none' keeps the fixed "
                        "threshold 0.8")
    p.add_argument("--seed", type=seed_type, default=0, metavar="N",
                   help="seed of the classifier's models (default 0)")
    from damperwatch.commands.vehicle import add_vehicle_argument

    add_vehicle_argument(p)
    p.set_defaults(run=run)


def _rate_or_none(text: str) -> float | None:
    """``--false-alarm-rate``: a number in (0, 1), or ``none``."""
    if text.strip().lower() == "none":
        return None
    try:
        rate = float(text)
    except ValueError:
        rate = float("nan")
    if not 0.0 < rate < 1.0:
        raise argparse.ArgumentTypeError(f"expected a rate in (0, 1) or 'none', got {text!r}")
    return rate


def _check_output(args) -> None:
    from damperwatch.atomic import check_writable
    from damperwatch.commands._common import input_paths

    check_writable(args.output, overwrite=args.overwrite,
                   inputs=[args.dataset, *input_paths(args)])


def _counted(records, bar):
    for record in records:
        yield record
        bar.update(1)


def _vehicle_params(args) -> dict:
    """``{"params": BogieParameters}`` of ``--vehicle`` for rms/kalman, else ``{}``."""
    from damperwatch.commands.vehicle import vehicle_from_args
    from damperwatch.exceptions import ParameterError

    params = vehicle_from_args(args)
    if params is None:
        return {}
    if args.detector == "classifier":
        raise ParameterError("--vehicle sets the model of the rms and kalman detectors; the "
                             "classifier learns the bogie from its dataset (make one with "
                             "damperwatch generate --vehicle FILE.toml)")
    return {"params": params}


def run(args: argparse.Namespace) -> int:
    """Fit, report, save.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    import time

    import numpy as np

    from damperwatch.commands._common import note, progress_bar
    from damperwatch.datasets.store import open_dataset
    from damperwatch.detectors.base import LABELS
    from damperwatch.detectors.persistence import save_detector
    from damperwatch.detectors.registry import make_detector, needs_training
    from damperwatch.exceptions import ParameterError

    if args.cv == 1:
        raise ParameterError("--cv must be 0 (no cross-validation) or at least 2 folds")
    _check_output(args)
    params = {}
    points = split_points(args.points)
    if points is not None:
        params["points"] = points
    trained = needs_training(args.detector)
    if trained:
        params["random_state"] = args.seed
        params["false_alarm_rate"] = args.false_alarm_rate
        if args.model:
            params["model"] = args.model
    elif args.model:
        raise ParameterError("--model chooses the classifier family; it applies only to "
                             "--detector classifier")
    params.update(_vehicle_params(args))
    detector = make_detector(args.detector, **params)
    start = time.perf_counter()
    with open_dataset(args.dataset) as ds:
        if trained:
            use = ds.select(failed=list(LABELS))
            left_out = len(ds) - len(use)
            note(f"{args.dataset}: {len(use)} records for training"
                  + (f" ({left_out} with two failed dampers left out)" if left_out else ""))
            if args.cv:
                from damperwatch.detectors.classifiers import MODELS, cross_validate_models

                cv = cross_validate_models(ds.records(use), n_splits=args.cv,
                                           points=detector.points, groups=detector.groups,
                                           random_state=args.seed)
                print(f"cross-validation, {args.cv} folds holding out realisations and speeds:")
                for model in MODELS:
                    r = cv[model]
                    levels = ", ".join(f"{k}: {100 * v:.1f}%"
                                       for k, v in r["isolation_by_level"].items())
                    print(f"  {model:9s} accuracy {100 * r['accuracy']:.1f}%, false alarms "
                          f"{100 * r['false_alarm_rate']:.1f}%, right damper by level "
                          f"{levels}, severity MAE {r['severity_mae']:.3f} "
                          f"({r['n_test']} held-out records, fits {r['fit_seconds']:.1f} s)")
            with progress_bar(len(use), "train") as bar:
                detector.fit(_counted(ds.records(use), bar))
            if args.false_alarm_rate is not None:
                note(f"decision threshold {detector.threshold_:.6f} (fault score 1 - P(none)),"
                     f" set on {detector.healthy_oof_scores_.size} healthy records scored out "
                     f"of fold for a false-alarm rate of {args.false_alarm_rate:g}")
        else:
            healthy = ds.select(failed="none")
            if len(healthy) > args.max_healthy:
                rng = np.random.default_rng(args.seed)
                healthy = np.sort(rng.choice(healthy, args.max_healthy, replace=False))
            note(f"{args.dataset}: calibrating {args.detector} on {len(healthy)} healthy "
                  "records")
            with progress_bar(len(healthy), "train") as bar:
                detector.fit(list(_counted(ds.records(healthy), bar)) if len(healthy) else None)
    save_detector(detector, args.output, overwrite=args.overwrite)
    note(f"fitted {args.detector} in {time.perf_counter() - start:.1f} s; wrote {args.output}")
    return 0
