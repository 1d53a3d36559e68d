"""``damperwatch evaluate``: run detectors on a held-out dataset; report, JSON and figures."""

from __future__ import annotations

import argparse

__all__ = ["build_detectors", "register", "run"]


def register(subparsers) -> None:
    """Add the ``evaluate`` parser."""
    p = subparsers.add_parser(
        "evaluate", help="measure detectors on a held-out dataset (report, JSON, PNG figures)",
        description="Run detectors on the records of a dataset and report the confusion matrix "
                    "over none/11/12/21/22, the right-damper rate per severity and per speed, "
                    "the false-alarm rate on healthy records and the severity error, against "
                    "the targets.  Writes evaluation.json and PNG figures to the output folder.")
    p.add_argument("dataset", metavar="DATASET.h5")
    p.add_argument("--detector", nargs="+", choices=["rms", "kalman", "classifier"],
                   metavar="NAME",
                   help="detectors to run: rms, kalman (model-based) and/or classifier (needs "
                        "--model); default rms and kalman, plus those of --model")
    p.add_argument("--model", nargs="+", default=[], metavar="MODEL",
                   help="trained model file(s) from damperwatch train")
    p.add_argument("-o", "--output", metavar="DIR",
                   help="folder for evaluation.json and the figures (default "
                        "DATASET-evaluation)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace existing evaluation files in the folder")
    p.add_argument("--max-records", type=int, metavar="N",
                   help="evaluate a random subset of N records (seeded by --seed)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="seed of the --max-records subset (default 0)")
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="worker processes (default 1; -1 = all cores)")
    from damperwatch.commands.vehicle import add_vehicle_argument

    add_vehicle_argument(p)
    p.set_defaults(run=run)


def build_detectors(names: list[str] | None, model_paths: list[str], params=None) -> dict:
    """Fitted detectors by name: loaded models, and model-based ones fitted with no data.

    ``params`` (a ``BogieParameters``, from ``--vehicle``) is the model of the
    model-based detectors made here; a loaded model keeps its own vehicle.

    Raises
    ------
    ParameterError
        ``classifier`` asked for without a model file, or a model-based detector
        whose module is missing.
    """
    from damperwatch.detectors.persistence import load_detector
    from damperwatch.detectors.registry import available_detectors, make_detector
    from damperwatch.exceptions import ParameterError

    loaded = {}
    for path in model_paths:
        det = load_detector(path)
        if det.name in loaded:
            raise ParameterError(f"two model files hold a {det.name} detector; give one")
        loaded[det.name] = det
    if names is None:
        names = [n for n in ("rms", "kalman") if n in available_detectors()]
    out = {}
    for name in dict.fromkeys([*names, *loaded]):
        if name in loaded:
            out[name] = loaded[name]
        elif name == "classifier":
            raise ParameterError("the classifier needs a trained model: pass --model MODEL "
                                 "(make one with damperwatch train)")
        else:
            out[name] = make_detector(name, **({} if params is None else
                                                {"params": params})).fit(None)
    return out


def run(args: argparse.Namespace) -> int:
    """Evaluate and report."""
    from pathlib import Path

    import numpy as np

    from damperwatch.datasets.store import open_dataset
    from damperwatch.detectors.evaluation import evaluate, format_report, write_evaluation
    from damperwatch.exceptions import ParameterError

    if args.max_records is not None and args.max_records < 1:
        raise ParameterError(f"--max-records must be >= 1, got {args.max_records}")
    output = Path(args.output) if args.output else Path(f"{Path(args.dataset).stem}-evaluation")
    if output.exists() and not output.is_dir():
        raise ParameterError(f"output folder {str(output)!r} is a file; give a folder")
    if output.is_dir() and not args.overwrite:
        clash = [n for n in ("evaluation.json", "confusion.png") if (output / n).exists()]
        if clash:
            raise ParameterError(f"{str(output / clash[0])!r} already exists; pass --overwrite "
                                 "to replace it or -o to write elsewhere")
    from damperwatch.commands.vehicle import vehicle_from_args

    detectors = build_detectors(args.detector, args.model, vehicle_from_args(args))
    with open_dataset(args.dataset) as ds:
        indices = np.flatnonzero(ds.done)
        if args.max_records is not None and args.max_records < len(indices):
            rng = np.random.default_rng(args.seed)
            indices = np.sort(rng.choice(indices, args.max_records, replace=False))
        print(f"evaluating {', '.join(detectors)} on {len(indices)} records of {args.dataset}")
        result = evaluate(detectors, ds, indices=indices, n_jobs=args.jobs)
    result["dataset"] = str(args.dataset)
    files = write_evaluation(result, output, overwrite=True)
    print(format_report(result))
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0
