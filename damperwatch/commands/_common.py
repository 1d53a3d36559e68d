"""Argument helpers shared by several commands."""

from __future__ import annotations

import argparse

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.dofs import CORNERS
from damperwatch.simulators.parameters import DamperState
from damperwatch.simulators.track import QUALITY_SIGMA, SYNTHESES, TrackSettings

__all__ = ["add_damper_arguments", "add_track_arguments", "damper_from_args", "parse_corner_value",
           "track_from_args"]


def parse_corner_value(text: str) -> tuple[str, float]:
    """Parse ``"JK=FRACTION"`` (e.g. ``"21=0.4"``) into ``("21", 0.4)``."""
    corner, sep, value = text.partition("=")
    corner = corner.strip()
    if not sep or corner not in CORNERS:
        raise argparse.ArgumentTypeError(
            f"expected JK=FRACTION with JK one of {', '.join(CORNERS)}, got {text!r}"
        )
    try:
        return corner, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"fraction in {text!r} is not a number") from None


def add_damper_arguments(parser: argparse.ArgumentParser) -> None:
    """``--damper JK=FRACTION`` and ``--spring JK=FRACTION`` (repeatable)."""
    parser.add_argument("--damper", action="append", type=parse_corner_value, default=[],
                        metavar="JK=FRACTION",
                        help="remaining damping of corner JK as a fraction of c_b "
                             "(repeatable; e.g. --damper 21=0.4); default: all healthy")
    parser.add_argument("--spring", action="append", type=parse_corner_value, default=[],
                        metavar="JK=FRACTION",
                        help="spring stiffness of corner JK as a fraction of k_b (repeatable)")


def damper_from_args(args: argparse.Namespace) -> DamperState:
    """The damper state described by ``--damper`` / ``--spring``."""
    return DamperState(dict(args.damper), dict(args.spring))


def add_track_arguments(parser: argparse.ArgumentParser) -> None:
    """Track options: length, quality or sigma, synthesis, cross-level, seed."""
    parser.add_argument("--length", type=float, default=2000.0, metavar="M",
                        help="track length in m (default 2000)")
    quality = parser.add_mutually_exclusive_group()
    quality.add_argument("--sigma", type=float, metavar="MM",
                         help="standard deviation of the vertical level over 3-25 m, in mm")
    quality.add_argument("--quality", choices=sorted(QUALITY_SIGMA), type=str.upper,
                         help="UIC 518 quality index at 120-160 km/h (QN1 = 1.4 mm, "
                              "QN2 = 1.7 mm); default QN1")
    parser.add_argument("--synthesis", choices=SYNTHESES, default="paper",
                        help="paper: fixed amplitudes, random phases (eq. 42-43); "
                             "gaussian: random amplitudes too (default paper)")
    parser.add_argument("--cross-level", type=float, default=0.0, metavar="MM",
                        help="standard deviation of the cross-level over 3-25 m, in mm "
                             "(default 0: both rails alike, as in the paper)")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="seed of the track synthesis (default 0)")


def track_from_args(args: argparse.Namespace) -> TrackSettings:
    """The track settings described by the track options (mm converted to m)."""
    if args.sigma is not None:
        sigma = args.sigma * 1e-3
    else:
        sigma = QUALITY_SIGMA[args.quality or "QN1"]
    if args.seed is not None and args.seed < 0:
        raise ParameterError(f"--seed must be a non-negative integer, got {args.seed}")
    return TrackSettings(length=args.length, sigma=sigma, synthesis=args.synthesis,
                         cross_level_sigma=args.cross_level * 1e-3)
