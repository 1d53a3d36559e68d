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
    """Add the ``simulate`` parser."""
    p = subparsers.add_parser(
        "simulate", help="simulate the bogie on a synthesised track and print RMS and peaks",
        description="Simulate the 22-DOF bogie-track model at one speed and print the RMS and "
                    "maximum acceleration at B, B11, B12, B21, B22 (lead-in excluded).")
    p.add_argument("--speed", type=float, default=140.0, metavar="KMH",
                   help="running speed in km/h (default 140)")
    add_damper_arguments(p)
    add_track_arguments(p)
    add_vehicle_argument(p)
    p.add_argument("--fs", type=float, default=500.0, metavar="HZ",
                   help="sampling rate in Hz (default 500)")
    p.add_argument("-o", "--output", metavar="FILE.csv",
                   help="write time_s,B,B11,B12,B21,B22 (s; m/s^2) to this CSV file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Simulate, print the table, write the CSV if asked."""
    from damperwatch.atomic import check_writable
    from damperwatch.datasets.csvio import write_csv
    from damperwatch.simulators.simulate import simulate, steady_state_rms
    from damperwatch.simulators.track import synthesise

    damper = damper_from_args(args)
    track = track_from_args(args)
    params = vehicle_from_args(args)
    if args.output:
        check_writable(args.output)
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
        write_csv(record, args.output)
        print(f"wrote {args.output}")
    return 0
