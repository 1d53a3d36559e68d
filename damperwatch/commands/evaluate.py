"""``damperwatch evaluate``: run detectors on a held-out dataset; report, JSON and figures."""

from __future__ import annotations

import argparse

__all__ = ["EVALUATION_FILES", "build_detectors", "register", "run"]

#: The files ``evaluate`` writes into its output folder; ``evaluation.json``,
#: published last, marks the folder as complete.
EVALUATION_FILES = ("evaluation.json", "confusion.png", "accuracy_vs_severity.png",
                    "accuracy_vs_speed.png")


def register(subparsers) -> None:
    """Add the ``evaluate`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    from damperwatch.commands._common import ListAction, jobs_type, positive_int, seed_type
    from damperwatch.detectors.registry import detector_names

    p = subparsers.add_parser(
        "evaluate", help="measure detectors on a held-out dataset (report, JSON, PNG figures)",
        description="Run detectors on the records of a dataset and report the confusion matrix "
                    "over none/11/12/21/22, the right-damper rate per severity and per speed, "
                    "the false-alarm rate on healthy records and the severity error, against "
                    "the targets.  Writes evaluation.json and PNG figures to the output folder.")
    p.add_argument("dataset", metavar="DATASET.h5")
    p.add_argument("--detector", action=ListAction, vocabulary=detector_names(),
                   metavar="NAME",
                   help=f"detectors to run, any of {', '.join(detector_names())} (space- or "
                        "comma-separated; those that need training need --model); default the "
                        "model-based ones, plus those of --model")
    p.add_argument("--model", action=ListAction, default=[], metavar="MODEL",
                   help="trained model file(s) from damperwatch train")
    p.add_argument("-o", "--output", metavar="DIR",
                   help="folder for evaluation.json and the figures (default "
                        "DATASET-evaluation)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace existing evaluation files in the folder")
    p.add_argument("--max-records", type=positive_int, metavar="N",
                   help="evaluate a random subset of N records (seeded by --seed)")
    p.add_argument("--seed", type=seed_type, default=0, metavar="N",
                   help="seed of the --max-records subset (default 0)")
    p.add_argument("--jobs", type=jobs_type, default=1, metavar="N",
                   help="worker processes (default 1; -1 = all cores)")
    from damperwatch.commands.vehicle import add_vehicle_argument

    add_vehicle_argument(p)
    p.set_defaults(run=run)


def build_detectors(names: list[str] | None, model_paths: list[str], params=None) -> dict:
    """Fitted detectors by name: loaded models, and model-based ones fitted with no data.

    Parameters
    ----------
    names : list of str or None
        Detectors asked for; None: the model-based ones.
    model_paths : list of str
        Model files from ``damperwatch train``.
    params : BogieParameters, optional
        The model of the model-based detectors made here (``--vehicle``); a
        loaded model keeps its own vehicle.

    Raises
    ------
    ParameterError
        ``classifier`` asked for without a model file, or a model-based detector
        whose module is missing.
    """
    from damperwatch.detectors.persistence import load_detector
    from damperwatch.detectors.registry import (
        check_fitted_without_data,
        make_detector,
        model_based_detectors,
        needs_training,
    )
    from damperwatch.exceptions import ParameterError

    loaded = {}
    for path in model_paths:
        det = load_detector(path)
        if det.name in loaded:
            raise ParameterError(f"two model files hold a {det.name} detector; give one")
        loaded[det.name] = det
    if names is None:
        names = list(model_based_detectors())
    out = {}
    for name in dict.fromkeys([*names, *loaded]):
        if name in loaded:
            out[name] = loaded[name]
        elif needs_training(name):
            check_fitted_without_data(name)
        else:
            out[name] = make_detector(name, **({} if params is None else
                                                {"params": params})).fit(None)
    return out


class _Counted:
    """A dataset whose ``records`` advance a progress bar (one step per record read)."""

    def __init__(self, dataset, bar) -> None:
        self._dataset, self._bar = dataset, bar

    def __len__(self) -> int:
        return len(self._dataset)

    def __getattr__(self, name):
        return getattr(self._dataset, name)

    def records(self, indices=None):
        for record in self._dataset.records(indices):
            yield record
            self._bar.update(1)


def run(args: argparse.Namespace) -> int:
    """Evaluate and report.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    from pathlib import Path

    import numpy as np

    from damperwatch.atomic import atomic_folder, check_outputs
    from damperwatch.commands._common import input_paths, note, progress_bar
    from damperwatch.datasets.store import open_dataset
    from damperwatch.detectors.evaluation import evaluate, format_report, write_evaluation
    from damperwatch.exceptions import ParameterError

    if args.max_records is not None and args.max_records < 1:
        raise ParameterError(f"--max-records must be >= 1, got {args.max_records}")
    output = Path(args.output) if args.output else Path(f"{Path(args.dataset).stem}-evaluation")
    if output.exists() and not output.is_dir():
        raise ParameterError(f"output folder {str(output)!r} is a file; give a folder")
    check_outputs([output / n for n in EVALUATION_FILES], overwrite=args.overwrite,
                  inputs=[args.dataset, *args.model, *input_paths(args)])
    from damperwatch.commands.vehicle import vehicle_from_args

    detectors = build_detectors(args.detector, args.model, vehicle_from_args(args))
    with open_dataset(args.dataset) as ds:
        indices = np.flatnonzero(ds.done)
        if args.max_records is not None and args.max_records < len(indices):
            rng = np.random.default_rng(args.seed)
            indices = np.sort(rng.choice(indices, args.max_records, replace=False))
        note(f"evaluating {', '.join(detectors)} on {len(indices)} records of {args.dataset}")
        with progress_bar(len(indices) * len(detectors), "evaluate") as bar:
            result = evaluate(detectors, _Counted(ds, bar), indices=indices, n_jobs=args.jobs)
    result["dataset"] = str(args.dataset)
    with atomic_folder(output, marker=EVALUATION_FILES[0]) as staged:
        files = write_evaluation(result, staged, overwrite=True)
    print(format_report(result))
    note(f"wrote {', '.join(str(output / f.name) for f in files)}")
    return 0
