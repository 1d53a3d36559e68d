"""``damperwatch modes``: the modal table of the model for a damper state."""

from __future__ import annotations

__all__ = ["register", "run"]

import argparse

from damperwatch.commands._common import add_damper_arguments, damper_from_args
from damperwatch.commands.vehicle import add_vehicle_argument, vehicle_from_args


def register(subparsers) -> None:
    """Add the ``modes`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    p = subparsers.add_parser(
        "modes", help="print natural frequencies, damping ratios and mode labels",
        description="Modal analysis of the 22-state bogie-track model.")
    add_damper_arguments(p)
    add_vehicle_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Print the modal table.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    from damperwatch.simulators.modes import format_modes, modes

    damper = damper_from_args(args)
    print(f"modes of the bogie-track model, dampers {damper.damping_dict()}")
    print(format_modes(modes(params=vehicle_from_args(args), damper=damper)))
    return 0
