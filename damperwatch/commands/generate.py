"""``damperwatch generate``: a labelled synthetic dataset into one HDF5 file.

Running the same command again resumes an interrupted run; other settings on
an existing file are an error; ``--overwrite`` starts over.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["check_dataset_size", "parse_axis", "register", "run", "spec_from_args"]

#: Default speeds [km/h]: the paper's 120-160 km/h band and below.
DEFAULT_SPEEDS = ("80", "100", "120", "140", "160")
DEFAULT_REALISATIONS = 10


def parse_axis(tokens: list[str], scale: float = 1.0, named: dict[str, float] | None = None):
    """Grid values or one ``LO:HI`` range from command-line tokens, times ``scale``.

    ``["80", "120"]`` -> ``(80.0, 120.0)``; ``["80:160"]`` -> ``Range(80, 160)``;
    names in ``named`` (e.g. QN1) give their value as is (already SI).

    Parameters
    ----------
    tokens : list of str
        The option's values.
    scale : float
        Factor from the option's unit to SI (1e-3 for mm).
    named : dict of str to float, optional
        Names accepted as values, with their SI value.
    """
    from damperwatch.datasets.spec import Range
    from damperwatch.exceptions import ParameterError

    if any(":" in t for t in tokens):
        if len(tokens) != 1:
            raise ParameterError(f"give either values or one LO:HI range, not {' '.join(tokens)}")
        low, _, high = tokens[0].partition(":")
        try:
            return Range(float(low) * scale, float(high) * scale)
        except ValueError:
            raise ParameterError(f"range {tokens[0]!r} must be LO:HI with two numbers") from None
    values = []
    for t in tokens:
        if named and t.upper() in named:
            values.append(named[t.upper()])
            continue
        try:
            values.append(float(t) * scale)
        except ValueError:
            names = f" or one of {', '.join(sorted(named))}" if named else ""
            raise ParameterError(f"{t!r} is not a number{names}") from None
    return tuple(values)


def _noise(tokens: list[str]) -> tuple[float, float]:
    from damperwatch.exceptions import ParameterError

    absolute = relative = 0.0
    for t in tokens:
        try:
            if t.endswith("%"):
                relative = float(t[:-1]) / 100.0
            else:
                absolute = float(t)
        except ValueError:
            raise ParameterError(
                f"--noise value {t!r} must be a level in m/s^2 (e.g. 0.02) or a percentage "
                "of the RMS (e.g. 2%)") from None
    return absolute, relative


def register(subparsers) -> None:
    """Add the ``generate`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    from damperwatch.commands._common import (
        ListAction,
        components_type,
        jobs_type,
        nonnegative_int,
        positive_int,
        seed_type,
    )
    from damperwatch.simulators.dofs import CORNERS, POINTS

    p = subparsers.add_parser(
        "generate", help="generate a labelled synthetic fault dataset (HDF5)",
        description="Simulate every damper state over a grid of speeds and tracks and store "
                    "the accelerations with their labels in one HDF5 file. Resumes an "
                    "interrupted run of the same command. Lengths in the track options are "
                    "in mm, as in damperwatch simulate.")
    p.add_argument("-o", "--output", required=True, metavar="FILE.h5", help="output file")
    from damperwatch.commands.vehicle import add_vehicle_argument

    add_vehicle_argument(p)
    p.add_argument("--speed-ramp", type=float, default=0.0, metavar="KMH",
                   help="speed change over each record in km/h: a record's speed is its start "
                        "speed, changing linearly with distance by KMH (negative: braking); "
                        "records carry their speed per sample (default 0: constant)")
    g = p.add_argument_group("damper states")
    g.add_argument("--dampers", action=ListAction, vocabulary=CORNERS,
                   default=["11", "12", "21", "22"], metavar="JK",
                   help="dampers degraded one at a time (default 11 12 21 22)")
    g.add_argument("--levels", action=ListAction, item_type=float,
                   default=[0.8, 0.6, 0.4, 0.2, 0.0],
                   metavar="F", help="remaining damping of a degraded damper, fractions of c_b "
                                     "(default 0.8 0.6 0.4 0.2 0, the paper's)")
    g.add_argument("--pairs", action=ListAction, nargs="*", metavar="JK+JK",
                   help="also degrade two dampers at once (each at every level); no value = "
                        "all six pairs, or e.g. --pairs 11+22 12+21")
    g.add_argument("--healthy-repeats", type=nonnegative_int, default=5, metavar="N",
                   help="healthy records per cell (default 5: as many healthy records as "
                        "records of each damper at the five default levels)")
    g.add_argument("--no-healthy", action="store_true", help="leave the healthy bogie out")
    g = p.add_argument_group("running conditions")
    g.add_argument("--speeds", action=ListAction, default=list(DEFAULT_SPEEDS), metavar="KMH",
                   help="speeds in km/h, or LO:HI drawn per record (default 80 100 120 140 160)")
    g.add_argument("--sigma", action=ListAction, default=["QN1"], metavar="MM",
                   help="track quality: QN1, QN2, values in mm, or LO:HI mm drawn per record "
                        "(default QN1 = 1.4 mm)")
    g.add_argument("--synthesis", action=ListAction, default=["paper"],
                   vocabulary=["paper", "gaussian", "both"],
                   help="paper: fixed amplitudes; gaussian: random amplitudes (default paper)")
    g.add_argument("--cross-level", action=ListAction, default=["0"], metavar="MM",
                   help="cross-level std over 3-25 m in mm, values or LO:HI (default 0)")
    g.add_argument("--tolerance", type=float, default=0.0, metavar="FRAC",
                   help="tolerance of healthy dampers and of springs, e.g. 0.05 = +/-5%% "
                        "drawn per corner and record (default 0)")
    g.add_argument("--damper-tolerance", type=float, metavar="FRAC",
                   help="tolerance of healthy dampers only (overrides --tolerance)")
    g.add_argument("--spring-tolerance", type=float, metavar="FRAC",
                   help="tolerance of springs only (overrides --tolerance)")
    g.add_argument("--perturb", type=float, default=0.0, metavar="FRAC",
                   help="relative perturbation of the bogie's masses, inertias, stiffnesses "
                        "and damping per record (a bogie unlike the detector's model)")
    g.add_argument("--noise", action=ListAction, default=[], metavar="LEVEL",
                   help="sensor noise: a std in m/s^2 (0.02) and/or a percentage of the RMS "
                        "(2%%)")
    g = p.add_argument_group("records")
    g.add_argument("--realisations", type=positive_int, default=DEFAULT_REALISATIONS, metavar="N",
                   help=f"independent tracks per cell (default {DEFAULT_REALISATIONS})")
    g.add_argument("--paired", action="store_true",
                   help="all damper states of a cell run over the same track")
    g.add_argument("--length", type=float, default=2000.0, metavar="M",
                   help="track length in m (default 2000)")
    g.add_argument("--track-components", type=components_type, default=300, metavar="N|auto",
                   help="spectral components of the synthesised track (default 300, the "
                        "paper's: the track repeats every 920 m, so a longer record runs "
                        "over the same track again); 'auto': as many as --length needs "
                        "for the track not to repeat")
    g.add_argument("--fs", type=float, default=500.0, metavar="HZ",
                   help="sampling rate in Hz (default 500)")
    g.add_argument("--channels", action=ListAction, vocabulary=POINTS,
                   default=["B", "B11", "B12", "B21", "B22"],
                   metavar="POINT", help="points to store (default all five)")
    g.add_argument("--seed", type=seed_type, default=0, metavar="N",
                   help="dataset seed (default 0)")
    g = p.add_argument_group("execution")
    g.add_argument("--jobs", type=jobs_type, default=-1, metavar="N",
                   help="worker processes (default -1: all cores)")
    g.add_argument("--dask", metavar="ADDRESS",
                   help="run on a Dask cluster through joblib, e.g. tcp://host:8786")
    g.add_argument("--compression", choices=["blosc2-lz4", "blosc2-zstd", "gzip", "none"],
                   help="chunk compression of a new file (default blosc2-lz4, which readers "
                        "open with h5py after `import hdf5plugin`; gzip for readers without "
                        "the plugin, e.g. MATLAB)")
    g.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: on a terminal only)")
    g.add_argument("--overwrite", action="store_true",
                   help="replace an existing output file instead of resuming it")
    p.set_defaults(run=run)


def _check_mm_tokens(option: str, tokens: list[str], named=(), zero_ok: bool = False) -> None:
    """Refuse mm values that are no track irregularity (metres given for mm)."""
    from damperwatch.commands._common import check_mm

    for token in tokens:
        if token.upper() in named:
            continue
        for part in token.split(":"):
            try:
                value = float(part)
            except ValueError:
                continue  # parse_axis names the malformed value
            check_mm(option, value, zero_ok=zero_ok)


def spec_from_args(args: argparse.Namespace):
    """The :class:`DatasetSpec` the options describe (mm converted to m).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``generate`` options.
    """
    from damperwatch.datasets.spec import DatasetSpec
    from damperwatch.simulators.track import QUALITY_SIGMA

    _check_mm_tokens("--sigma", args.sigma, QUALITY_SIGMA)
    _check_mm_tokens("--cross-level", args.cross_level, zero_ok=True)

    noise_abs, noise_rel = _noise(args.noise)
    pairs = () if args.pairs is None else ("pairs" if not args.pairs else tuple(args.pairs))
    tol = args.tolerance
    return DatasetSpec(
        corners=tuple(args.dampers), levels=tuple(args.levels), healthy=not args.no_healthy,
        healthy_repeats=args.healthy_repeats, combinations=pairs,
        speeds=parse_axis(args.speeds),
        sigma=parse_axis(args.sigma, 1e-3, QUALITY_SIGMA),
        synthesis=tuple(args.synthesis),
        cross_level=parse_axis(args.cross_level, 1e-3),
        damper_tolerance=tol if args.damper_tolerance is None else args.damper_tolerance,
        spring_tolerance=tol if args.spring_tolerance is None else args.spring_tolerance,
        noise_abs=noise_abs, noise_rel=noise_rel, parameter_perturbation=args.perturb,
        length=args.length, n_components=args.track_components, fs=args.fs,
        realisations=args.realisations, seed=args.seed,
        paired=args.paired, channels=tuple(args.channels))


def _with_vehicle(spec, args: argparse.Namespace):
    """The spec with the bogie of ``--vehicle`` and the ``--speed-ramp`` (if given)."""
    import dataclasses

    from damperwatch.commands.vehicle import vehicle_from_args

    params = vehicle_from_args(args)
    changes = {} if params is None else {"params": params}
    if getattr(args, "speed_ramp", 0.0):
        changes["speed_ramp"] = args.speed_ramp
    return dataclasses.replace(spec, **changes) if changes else spec


def check_dataset_size(spec, out, overwrite: bool = False) -> int:
    """Refuse a run whose records or file cannot fit; return the file's size estimate.

    Each record must fit in memory (:func:`~damperwatch.simulators.checks.check_record_size`)
    and the file, at most ``n_records x channels x max_samples x 4`` bytes
    (float32, before compression), must fit on the disk holding ``out``.

    Parameters
    ----------
    spec : DatasetSpec
        The settings.
    out : Path
        The output file.
    overwrite : bool
        The old file will be replaced (its size is not counted as reusable;
        the new file is written beside it first).

    Returns
    -------
    int
        Upper estimate of the file size [bytes].
    """
    import shutil

    from damperwatch.exceptions import ParameterError
    from damperwatch.simulators.checks import check_record_size

    check_record_size(spec.length, spec.min_speed_kmh, spec.fs)
    estimate = spec.n_records * len(spec.channels) * spec.max_samples * 4
    folder = out.parent if str(out.parent) else Path(".")
    reusable = out.stat().st_size if out.is_file() and not overwrite else 0
    needed = max(estimate - reusable, 0)
    if folder.is_dir():
        free = shutil.disk_usage(folder).free
        if needed > free:
            raise ParameterError(
                f"{spec.n_records} records need up to {needed / 1e9:.3g} GB but "
                f"{str(folder)!r} has {free / 1e9:.3g} GB free; free some space, write "
                "elsewhere (-o) or make fewer or shorter records (--realisations, --length)")
    return estimate


def _generate(args: argparse.Namespace, spec, path: Path) -> None:
    from damperwatch.datasets.generate import generate

    generate(spec, path, n_jobs=-1 if args.dask else args.jobs, overwrite=args.overwrite,
             progress=False if getattr(args, "verbosity", 0) == -1 else args.progress,
             backend="dask" if args.dask else None,
             compression=args.compression)


def run(args: argparse.Namespace) -> int:
    """Generate (or resume) the dataset and print a summary.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    import sys
    import time

    from damperwatch.atomic import (
        atomic_output,
        check_not_input,
        check_writable,
        file_lock,
        remove_stale,
    )
    from damperwatch.commands._common import input_paths, note
    from damperwatch.datasets.generate import check_feasible, keep_large_arrays_mapped
    from damperwatch.datasets.store import open_dataset
    from damperwatch.exceptions import DamperwatchError, ParameterError

    keep_large_arrays_mapped()  # this process is ours: record-sized arrays reuse their pages
    spec = spec_from_args(args)
    spec = _with_vehicle(spec, args)
    check_feasible(spec)
    out = Path(args.output)
    check_not_input(out, input_paths(args))
    check_dataset_size(spec, out, overwrite=args.overwrite)
    client = None
    if args.dask:
        try:
            from distributed import Client
        except ImportError:
            raise ParameterError("--dask needs dask.distributed: "
                                 "pip install 'damperwatch[distributed]'") from None
        try:
            client = Client(args.dask, timeout="10s")
        except OSError as exc:
            raise ParameterError(f"cannot reach the Dask scheduler {args.dask}: {exc}") from None
    already = 0
    if out.exists() and not args.overwrite:
        try:
            with open_dataset(out, allow_incomplete=True) as ds:
                already = ds.n_done
        except DamperwatchError:
            pass  # generate() says what is wrong with the file
    note(spec.summary())
    estimate = spec.n_records * len(spec.channels) * spec.max_samples * 4
    note(f"size: {spec.n_records} records, up to {estimate / 1e9:.3g} GB before compression")
    start = time.perf_counter()
    try:
        # The lock keeps a second run from writing (or replacing) the file meanwhile.
        check_writable(out, overwrite=True)  # the folder exists, before the lock file
        with file_lock(out, "generating"):
            remove_stale(out)
            if args.overwrite and out.exists():
                # The new file is written beside the old, which stays whole until the
                # new one is complete (a kill leaves the old file and a stale part).
                with atomic_output(out, overwrite=True) as part:
                    part.unlink()
                    _generate(args, spec, part)
            else:
                _generate(args, spec, out)
    except KeyboardInterrupt:
        kept = "the old file is unchanged" if args.overwrite else (
            f"the records written so far are kept in {out} -- run the same command again to "
            "finish it")
        print(f"damperwatch generate: interrupted; {kept}", file=sys.stderr)
        return 130
    finally:
        if client is not None:
            client.close()
    elapsed = time.perf_counter() - start
    with open_dataset(out) as ds:
        counts = ds.counts("failed")
        n = len(ds)
    size = out.stat().st_size
    note = "" if not already else (
        " (already complete)" if already == n else f" (resumed: {already} were already done)")
    print(f"{out}: {n} records{note}, {size / 1e6:.1f} MB ({size / n / 1e3:.0f} kB per record) "
          f"in {elapsed:.1f} s")
    print("records per failed damper: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return 0
