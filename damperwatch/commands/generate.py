"""``damperwatch generate``: a labelled synthetic dataset into one HDF5 file.

Running the same command again resumes an interrupted run; other settings on
an existing file are an error; ``--overwrite`` starts over.
"""

from __future__ import annotations

import argparse

__all__ = ["parse_axis", "register", "run"]

#: Default speeds [km/h]: the paper's 120-160 km/h band and below.
DEFAULT_SPEEDS = ("80", "100", "120", "140", "160")
DEFAULT_REALISATIONS = 10


def parse_axis(tokens: list[str], scale: float = 1.0, named: dict[str, float] | None = None):
    """Grid values or one ``LO:HI`` range from command-line tokens, times ``scale``.

    ``["80", "120"]`` -> ``(80.0, 120.0)``; ``["80:160"]`` -> ``Range(80, 160)``;
    names in ``named`` (e.g. QN1) give their value as is (already SI).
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
    """Add the ``generate`` parser."""
    p = subparsers.add_parser(
        "generate", help="generate a labelled synthetic fault dataset (HDF5)",
        description="Simulate every damper state over a grid of speeds and tracks and store "
                    "the accelerations with their labels in one HDF5 file. Resumes an "
                    "interrupted run of the same command. Lengths in the track options are "
                    "in mm, as in damperwatch simulate.")
    p.add_argument("-o", "--output", required=True, metavar="FILE.h5", help="output file")
    g = p.add_argument_group("damper states")
    g.add_argument("--dampers", nargs="+", default=["11", "12", "21", "22"], metavar="JK",
                   help="dampers degraded one at a time (default 11 12 21 22)")
    g.add_argument("--levels", nargs="+", type=float, default=[0.8, 0.6, 0.4, 0.2, 0.0],
                   metavar="F", help="remaining damping of a degraded damper, fractions of c_b "
                                     "(default 0.8 0.6 0.4 0.2 0, the paper's)")
    g.add_argument("--pairs", nargs="*", metavar="JK+JK",
                   help="also degrade two dampers at once (each at every level); no value = "
                        "all six pairs, or e.g. --pairs 11+22 12+21")
    g.add_argument("--healthy-repeats", type=int, default=5, metavar="N",
                   help="healthy records per cell (default 5: as many healthy records as "
                        "records of each damper at the five default levels)")
    g.add_argument("--no-healthy", action="store_true", help="leave the healthy bogie out")
    g = p.add_argument_group("running conditions")
    g.add_argument("--speeds", nargs="+", default=list(DEFAULT_SPEEDS), metavar="KMH",
                   help="speeds in km/h, or LO:HI drawn per record (default 80 100 120 140 160)")
    g.add_argument("--sigma", nargs="+", default=["QN1"], metavar="MM",
                   help="track quality: QN1, QN2, values in mm, or LO:HI mm drawn per record "
                        "(default QN1 = 1.4 mm)")
    g.add_argument("--synthesis", nargs="+", default=["paper"],
                   choices=["paper", "gaussian", "both"],
                   help="paper: fixed amplitudes; gaussian: random amplitudes (default paper)")
    g.add_argument("--cross-level", nargs="+", default=["0"], metavar="MM",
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
    g.add_argument("--noise", nargs="+", default=[], metavar="LEVEL",
                   help="sensor noise: a std in m/s^2 (0.02) and/or a percentage of the RMS "
                        "(2%%)")
    g = p.add_argument_group("records")
    g.add_argument("--realisations", type=int, default=DEFAULT_REALISATIONS, metavar="N",
                   help=f"independent tracks per cell (default {DEFAULT_REALISATIONS})")
    g.add_argument("--paired", action="store_true",
                   help="all damper states of a cell run over the same track")
    g.add_argument("--length", type=float, default=2000.0, metavar="M",
                   help="track length in m (default 2000)")
    g.add_argument("--fs", type=float, default=500.0, metavar="HZ",
                   help="sampling rate in Hz (default 500)")
    g.add_argument("--channels", nargs="+", default=["B", "B11", "B12", "B21", "B22"],
                   metavar="POINT", help="points to store (default all five)")
    g.add_argument("--seed", type=int, default=0, metavar="N", help="dataset seed (default 0)")
    g = p.add_argument_group("execution")
    g.add_argument("--jobs", type=int, default=-1, metavar="N",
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


def spec_from_args(args: argparse.Namespace):
    """The :class:`DatasetSpec` the options describe (mm converted to m)."""
    from damperwatch.datasets.spec import DatasetSpec
    from damperwatch.simulators.track import QUALITY_SIGMA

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
        length=args.length, fs=args.fs, realisations=args.realisations, seed=args.seed,
        paired=args.paired, channels=tuple(args.channels))


def run(args: argparse.Namespace) -> int:
    """Generate (or resume) the dataset and print a summary."""
    import sys
    import time
    from pathlib import Path

    from damperwatch.datasets.generate import check_feasible, generate
    from damperwatch.datasets.store import open_dataset
    from damperwatch.exceptions import DamperwatchError, ParameterError

    spec = spec_from_args(args)
    check_feasible(spec)
    out = Path(args.output)
    if args.jobs == 0:
        raise ParameterError("--jobs must be a non-zero integer (-1 = all cores)")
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
    print(spec.summary())
    start = time.perf_counter()
    try:
        generate(spec, out, n_jobs=-1 if args.dask else args.jobs, overwrite=args.overwrite,
                 progress=args.progress, backend="dask" if args.dask else None,
                 compression=args.compression)
    except KeyboardInterrupt:
        print(f"damperwatch generate: interrupted; the records written so far are kept in "
              f"{out} -- run the same command again to finish it", file=sys.stderr)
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
