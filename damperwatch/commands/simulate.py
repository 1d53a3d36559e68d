"""``damperwatch simulate``: one simulated record, its RMS table, optionally a CSV."""

from __future__ import annotations

__all__ = ["register", "run"]

import argparse

from damperwatch.commands._common import (
    add_damper_arguments,
    add_track_arguments,
    damper_from_args,
    track_from_args,
)
from damperwatch.commands.vehicle import add_vehicle_argument, vehicle_from_args


def register(subparsers) -> None:
    """Add the ``simulate`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    p = subparsers.add_parser(
        "simulate", help="simulate the bogie on a synthesised track and print RMS and peaks",
        description="Simulate the 22-DOF bogie-track model at one speed and print the RMS and "
                    "maximum acceleration at B, B11, B12, B21, B22 (lead-in excluded).")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--speed", type=parse_speed, default=140.0, metavar="KMH|V0:V1",
                       help="running speed in km/h (default 140), or V0:V1 for a speed "
                            "changing linearly with distance from V0 to V1 over the track")
    speed.add_argument("--speed-profile", metavar="FILE.csv",
                       help="speed along the track: a CSV of distance_m,speed_kmh rows "
                            "(linear between them); the record gets a speed_kmh column")
    add_damper_arguments(p)
    add_track_arguments(p)
    add_vehicle_argument(p)
    p.add_argument("--fs", type=float, default=500.0, metavar="HZ",
                   help="sampling rate in Hz (default 500)")
    p.add_argument("-o", "--output", metavar="FILE.csv",
                   help="write time_s,B,B11,B12,B21,B22 (s; m/s^2) to this CSV file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.set_defaults(run=run)


def parse_speed(text: str) -> float | tuple[float, float]:
    """``"140"`` -> 140.0; ``"80:140"`` -> (80.0, 140.0) (a ramp)."""
    parts = text.split(":")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected KMH or V0:V1 in km/h, got {text!r}") from None
    if len(values) > 2 or not all(0 < v <= 500 for v in values):
        raise argparse.ArgumentTypeError(f"speeds must be in (0, 500] km/h: KMH or V0:V1, got "
                                         f"{text!r}")
    return values[0] if len(values) == 1 else (values[0], values[1])


def _run_varying(args, damper, track, params) -> int:
    """``--speed V0:V1`` or ``--speed-profile``: the variable-speed simulation."""
    from damperwatch.atomic import check_writable
    from damperwatch.commands._common import input_paths
    from damperwatch.datasets.csvio import write_csv
    from damperwatch.simulators.variable_speed import SpeedProfile, simulate_varying_speed

    if args.speed_profile:
        plan = SpeedProfile.from_csv(args.speed_profile)
        what = f"speed profile {args.speed_profile}"
    else:
        plan = SpeedProfile.ramp(args.speed[0], args.speed[1], track.length)
        what = f"speed {args.speed[0]:g} -> {args.speed[1]:g} km/h over {track.length:g} m"
    if args.output:
        check_writable(args.output, overwrite=args.overwrite, inputs=input_paths(args))
    record = simulate_varying_speed(plan, damper, params, track=track, seed=args.seed,
                                    fs=args.fs)
    rms, peak = record.rms(), record.peak()
    print(f"bogie at {what}, dampers {damper.damping_dict()}, track sigma "
          f"{track.sigma * 1e3:.2f} mm ({track.synthesis}, seed {args.seed}), fs {args.fs:g} Hz")
    print(f"statistics over t = {record.analysis_start:.2f}-{record.duration:.2f} s (lead-in "
          f"excluded), mean speed {record.speed_kmh:.1f} km/h")
    print(f"{'point':<6} {'RMS [m/s^2]':>12} {'max [m/s^2]':>12}")
    for name in record.channels:
        print(f"{name:<6} {rms[name]:>12.4f} {peak[name]:>12.4f}")
    if args.output:
        write_csv(record, args.output, overwrite=args.overwrite)
        print(f"wrote {args.output} (with a speed_kmh column)")
    return 0


def run(args: argparse.Namespace) -> int:
    """Simulate, print the table, write the CSV if asked.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    from damperwatch.atomic import check_writable
    from damperwatch.commands._common import input_paths, note
    from damperwatch.datasets.csvio import write_csv
    from damperwatch.simulators.simulate import simulate, steady_state_rms
    from damperwatch.simulators.track import synthesise

    damper = damper_from_args(args)
    track = track_from_args(args)
    params = vehicle_from_args(args)
    if args.speed_profile or isinstance(args.speed, tuple):
        return _run_varying(args, damper, track, params)
    if args.output:
        check_writable(args.output, overwrite=args.overwrite, inputs=input_paths(args))
    profile = synthesise(track, args.seed)
    record = simulate(args.speed, damper, params, track=profile, fs=args.fs)
    closed = steady_state_rms(profile, args.speed, damper, params)
    rms, peak = record.rms(), record.peak()
    v = args.speed / 3.6
    print(f"bogie at {args.speed:g} km/h, dampers {damper.damping_dict()}, track sigma "
          f"{track.sigma * 1e3:.2f} mm ({track.synthesis}, seed {args.seed}), fs {args.fs:g} Hz")
    print(f"statistics over t = {record.analysis_start:.2f}-{record.duration:.2f} s "
          f"(x = {record.analysis_start * v:.0f}-{track.length:.0f} m; lead-in excluded)")
    print(f"{'point':<6} {'RMS [m/s^2]':>12} {'max [m/s^2]':>12} {'closed-form RMS':>16}")
    for name in record.channels:
        print(f"{name:<6} {rms[name]:>12.4f} {peak[name]:>12.4f} {closed[name]:>16.4f}")
    if args.output:
        write_csv(record, args.output, overwrite=args.overwrite)
        note(f"wrote {args.output}")
    return 0
