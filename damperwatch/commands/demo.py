"""``damperwatch demo``: the whole job on built-in defaults, in a few minutes.

Generate a small training dataset and a held-out test dataset under the hard
conditions (Gaussian track of unknown quality, cross-level, tolerances, a
bogie a few per cent off the model, sensor noise), train the classifier, save
it, evaluate the three detectors on the held-out records, export one record
to CSV and score it as a user would score a measured file; end with a short
monitoring history of one vehicle (healthy runs, then a damper slowly losing
damping) and its trend figure.
"""

from __future__ import annotations

import argparse

__all__ = ["DEMO_SPEEDS", "register", "run"]

#: Speeds of the demo datasets [km/h]: a grid, so that the model-based
#: detectors build their reference models once per speed.
DEMO_SPEEDS = (80.0, 120.0, 160.0)


def register(subparsers) -> None:
    """Add the ``demo`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    from damperwatch.commands._common import seed_type

    p = subparsers.add_parser(
        "demo", help="generate, train, evaluate and score on built-in defaults (a few minutes)",
        description=__doc__.split("\n\n")[1].replace("\n", " "))
    p.add_argument("-o", "--output", metavar="DIR",
                   help="folder for the datasets, model, figures and CSV (default: a "
                        "temporary folder, removed at the end)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace earlier demo files in the output folder")
    p.add_argument("--train-realisations", type=int, default=12, metavar="N",
                   help="track realisations per cell of the training set (25 x 3 speeds "
                        "records each; default 12)")
    p.add_argument("--test-realisations", type=int, default=1, metavar="N",
                   help="track realisations per cell of the test set (default 1)")
    p.add_argument("--jobs", type=int, default=2, metavar="N",
                   help="worker processes (default 2)")
    p.add_argument("--seed", type=seed_type, default=0, metavar="N",
                   help="seed of the training set; the test set uses N + 1 (default 0)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo and print its report.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    import contextlib
    import tempfile
    import time
    from pathlib import Path

    import numpy as np

    from damperwatch.atomic import atomic_folder, check_outputs
    from damperwatch.commands._common import note
    from damperwatch.commands.evaluate import EVALUATION_FILES
    from damperwatch.commands.score import score_files
    from damperwatch.datasets.csvio import export_csv
    from damperwatch.datasets.generate import generate
    from damperwatch.datasets.store import open_dataset
    from damperwatch.detectors.base import LABELS
    from damperwatch.detectors.classifiers import ClassifierDetector
    from damperwatch.detectors.evaluation import (
        evaluate,
        format_report,
        hard_conditions_spec,
        write_evaluation,
    )
    from damperwatch.detectors.persistence import load_detector, save_detector
    from damperwatch.detectors.registry import make_detector, model_based_detectors
    from damperwatch.exceptions import ParameterError

    for name in ("train_realisations", "test_realisations", "jobs"):
        value = getattr(args, name)
        if value < 1:
            raise ParameterError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    started = time.perf_counter()

    def step(text: str) -> None:
        note(f"[{time.perf_counter() - started:5.1f} s] {text}")

    names = {"train": "train.h5", "test": "test.h5", "model": "classifier.skops",
             "csv": "record.csv", "history": "history.sqlite", "trend": "trend_demo.png"}
    with contextlib.ExitStack() as stack:
        if args.output:
            final = Path(args.output)
            if final.exists() and not final.is_dir():
                raise ParameterError(f"output folder {str(final)!r} is a file; give a folder")
            check_outputs([*(final / n for n in names.values()),
                           *(final / "evaluation" / n for n in EVALUATION_FILES)],
                          overwrite=args.overwrite)
            # Everything is written into a temporary sibling folder and appears in
            # the output folder at once, the evaluation (the marker) last.
            folder = stack.enter_context(atomic_folder(final, marker="evaluation"))
        else:
            final = None
            folder = Path(stack.enter_context(tempfile.TemporaryDirectory(
                prefix="damperwatch-demo-")))
        paths = {key: folder / name for key, name in names.items()}
        train_spec = hard_conditions_spec(speeds=DEMO_SPEEDS,
                                          realisations=args.train_realisations, seed=args.seed)
        test_spec = hard_conditions_spec(speeds=DEMO_SPEEDS,
                                         realisations=args.test_realisations, seed=args.seed + 1)
        print("hard conditions: " + "; ".join(train_spec.summary().splitlines()[2:4]))
        step(f"generating {train_spec.n_records} training records ...")
        generate(train_spec, paths["train"], n_jobs=args.jobs, overwrite=True, progress=False)
        step(f"generating {test_spec.n_records} held-out test records (other seed) ...")
        generate(test_spec, paths["test"], n_jobs=args.jobs, overwrite=True, progress=False)

        step("training the classifier ...")
        with open_dataset(paths["train"]) as ds:
            classifier = ClassifierDetector(random_state=args.seed).fit(ds.records())
        save_detector(classifier, paths["model"], overwrite=True)
        detectors = {name: make_detector(name).fit(None)
                     for name in model_based_detectors()}
        detectors["classifier"] = load_detector(paths["model"])

        step(f"evaluating {', '.join(detectors)} on the held-out records ...")
        with open_dataset(paths["test"]) as ds:
            result = evaluate(detectors, ds, n_jobs=args.jobs)
            failed = ds.select(failed="21", level=0.2)
            index = int(failed[0]) if len(failed) else int(np.flatnonzero(ds.done)[0])
        files = write_evaluation(result, folder / "evaluation", overwrite=True)

        step(f"exporting test record {index} to CSV and scoring it ...")
        record = export_csv(paths["test"], index, paths["csv"], overwrite=True)
        labels = record.metadata["labels"]
        print(f"record {index}: damper {labels['failed']} at {labels['level']:g} of c_b, "
              f"{labels['speed_kmh']:g} km/h, sigma {labels['sigma'] * 1e3:.2f} mm, "
              f"cross-level {labels['cross_level'] * 1e3:.2f} mm")
        for det in detectors.values():
            score_files(det, [str(paths["csv"])], labels["speed_kmh"],
                        skip=record.analysis_start)

        print()
        print(format_report(result))
        unknown = [lab for lab in LABELS if result["label_counts"].get(lab, 0) == 0]
        if unknown:
            print(f"(no test records labelled {', '.join(unknown)})")
        step("monitoring history: one vehicle's runs scored into a database ...")
        from damperwatch.monitoring.demo import demo_history

        demo_history(folder, seed=args.seed, speeds=DEMO_SPEEDS, overwrite=args.overwrite)
        step("done")
        if final is not None:
            print(f"files in {final}: {', '.join(p.name for p in paths.values())}, "
                  + ", ".join(f"evaluation/{f.name}" for f in files) + ", history/")
        else:
            print("(files were in a temporary folder; pass -o DIR to keep them)")
    return 0
