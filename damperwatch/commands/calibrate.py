"""``damperwatch calibrate``: a model of one bogie from its own healthy recordings."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``calibrate`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    from damperwatch.commands._common import ListAction
    from damperwatch.commands.score import add_recording_arguments
    from damperwatch.commands.vehicle import add_vehicle_argument
    from damperwatch.detectors.registry import model_based_detectors
    from damperwatch.simulators.dofs import POINTS

    p = subparsers.add_parser(
        "calibrate", help="calibrate a detector on healthy recordings of one bogie (skops)",
        description="From CSV recordings of one bogie known to be healthy (any speeds and "
                    "tracks), identify the bogie parameters the records can tell (c_b, k_b, "
                    "m_b, J_btheta with the kalman detector) and the decision margin for the "
                    "false-alarm target, and save the detector as a model file for "
                    "damperwatch score --model.  The model is written only once the "
                    "calibration is complete.")
    p.add_argument("files", nargs="+", metavar="HEALTHY.csv")
    p.add_argument("-o", "--output", required=True, metavar="MODEL.skops",
                   help="model file to write")
    p.add_argument("--overwrite", action="store_true", help="replace an existing model file")
    p.add_argument("--detector", choices=model_based_detectors(), default="kalman",
                   help="detector to calibrate (default kalman; rms: the margin only)")
    p.add_argument("--points", action=ListAction, vocabulary=POINTS, metavar="POINT",
                   help="measured points the detector uses, e.g. B21 B22 or B21,B22 (default: "
                        "the detector's own)")
    p.add_argument("--false-alarm-rate", type=float, default=0.01, metavar="RATE",
                   help="target false-alarm rate on healthy runs as long as these (default "
                        "0.01; needs max(30, 0.3 / RATE) records)")
    add_vehicle_argument(p)
    add_recording_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Read, calibrate, report, save; returns the exit status.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
    import time

    from damperwatch.atomic import check_writable
    from damperwatch.commands._common import input_paths
    from damperwatch.commands.score import check_speed, read_options
    from damperwatch.commands.train import split_points
    from damperwatch.commands.vehicle import vehicle_from_args
    from damperwatch.datasets.csvio import read_csv
    from damperwatch.detectors.calibration import (
        MIN_IDENTIFY_POINTS,
        calibrate,
        required_records,
    )
    from damperwatch.detectors.persistence import save_detector
    from damperwatch.exceptions import InputDataError, ParameterError
    from damperwatch.simulators.parameters import PARAMETER_INFO

    check_writable(args.output, overwrite=args.overwrite, inputs=[*args.files, *input_paths(args)])
    rate = args.false_alarm_rate
    if not 0 < rate < 1:
        raise ParameterError(f"--false-alarm-rate must be in (0, 1), got {rate:g}")
    need = required_records(rate)
    if len(args.files) < need:
        raise InputDataError(f"calibration for a false-alarm rate of {rate:g} needs at least "
                             f"{need} healthy records; got {len(args.files)} file(s)")
    options = read_options(args)
    params = vehicle_from_args(args)
    records = []
    for path in args.files:
        record = read_csv(path, **options)
        check_speed(record, path)
        records.append(record)
    start = time.perf_counter()
    cal = calibrate(records, args.detector, points=split_points(args.points), params=params,
                    false_alarm_rate=rate)
    print(f"calibrated {args.detector} on {cal.n_records} healthy records "
          f"({cal.distance_m / 1e3:.1f} km) in {time.perf_counter() - start:.0f} s")
    points = cal.detector.points_
    if hasattr(cal.detector, "nuisance_estimates") and len(points) < MIN_IDENTIFY_POINTS:
        print(f"bogie parameters kept from the vehicle file: {len(points)} point(s) "
              f"({','.join(points)}) cannot identify them (at least {MIN_IDENTIFY_POINTS} "
              "needed); the margin is set for that bogie")
    if cal.history:
        print(f"{'parameter':<10} {'start':>12} {'identified':>12} {'change':>8}")
        for name in ("c_b", "k_b", "m_b", "J_btheta"):
            a, b = getattr(cal.start, name), getattr(cal.params, name)
            print(f"{name:<10} {a:>12.5g} {b:>12.5g} {b / a - 1:>+8.1%}  "
                  f"[{PARAMETER_INFO[name][0]}]")
    print(f"decision margin {cal.margin:.4g} for a false-alarm rate of {rate:g}")
    save_detector(cal.detector, args.output, overwrite=args.overwrite)
    print(f"wrote {args.output}")
    return 0
