"""``damperwatch reproduce``: the paper's figures and tables, computed from the model."""

from __future__ import annotations

import argparse

__all__ = ["DEFAULT_SEEDS", "QUICK_SEEDS", "register", "run"]

#: Seeds per condition and synthesis, full and quick runs.
DEFAULT_SEEDS = 20
QUICK_SEEDS = 3


def register(subparsers) -> None:
    """Add the ``reproduce`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    from damperwatch.commands._common import jobs_type, positive_int

    p = subparsers.add_parser(
        "reproduce", help="compute the paper's Figures 6-10 and Table 3 from the model",
        description="Compute the paper's experiments (Figure 6, Figures 7-10, Table 3) both in "
                    "closed form and from time-domain records over several seeds and both "
                    "track syntheses; write one PNG per figure, one CSV per table and a "
                    "report.md that embeds them.")
    p.add_argument("-o", "--output", default="reproduction", metavar="DIR",
                   help="output folder, created if needed; its files appear together once "
                        "complete (default: reproduction)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the files of an earlier run in a folder that is not empty")
    p.add_argument("--quick", action="store_true",
                   help=f"smoke test: 3 time-domain speeds, {QUICK_SEEDS} seeds (under a "
                        "minute)")
    p.add_argument("--jobs", type=jobs_type, default=1, metavar="N",
                   help="worker processes for the records (-1: all cores; default 1); the "
                        "results do not depend on it")
    p.add_argument("--seeds", type=positive_int, default=None, metavar="N",
                   help=f"track realisations per condition and synthesis, >= 2 (default "
                        f"{DEFAULT_SEEDS}, quick {QUICK_SEEDS})")
    from damperwatch.commands.vehicle import add_vehicle_argument

    add_vehicle_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Compute, write, say where.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    from damperwatch.atomic import atomic_folder, remove_stale
    from damperwatch.commands._common import note
    from damperwatch.commands.vehicle import vehicle_from_args
    from damperwatch.exceptions import ParameterError
    from damperwatch.experiments import ReproductionSettings, check_output_folder, reproduce

    seeds = args.seeds if args.seeds is not None else (QUICK_SEEDS if args.quick
                                                       else DEFAULT_SEEDS)
    vehicle = {} if args.vehicle is None else {"params": vehicle_from_args(args)}
    settings = ReproductionSettings(quick=args.quick, n_seeds=seeds, n_jobs=args.jobs,
                                    **vehicle)
    folder = check_output_folder(args.output)
    remove_stale(folder)
    if folder.is_dir() and any(folder.iterdir()) and not args.overwrite:
        raise ParameterError(f"output folder {str(folder)!r} is not empty; pass --overwrite to "
                             "replace an earlier reproduction in it, or give a new folder (-o)")
    result = reproduce(settings)
    with atomic_folder(folder, marker="report.md") as staged:
        written = result.write(staged)
    figures = sum(p.endswith(".png") for p in written)
    tables = sum(p.endswith(".csv") for p in written)
    print(f"wrote {figures} figures, {tables} tables and report.md to {folder}/ "
          f"({result.n_records} records, {result.elapsed:.0f} s)")
    note(f"report: {folder / 'report.md'}")
    return 0
