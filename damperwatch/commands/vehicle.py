"""``damperwatch vehicle``: the vehicle-file template; the ``--vehicle`` option."""

from __future__ import annotations

import argparse

__all__ = ["add_vehicle_argument", "register", "run", "vehicle_from_args"]


def add_vehicle_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--vehicle FILE.toml`` (the bogie's parameters; Table 1 by default).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser.
    """
    parser.add_argument("--vehicle", metavar="FILE.toml",
                        help="the bogie's parameters as TOML, keys the BogieParameters names "
                             "in SI units; keys left out keep Table 1 (template: damperwatch "
                             "vehicle --template)")


def vehicle_from_args(args: argparse.Namespace):
    """The ``BogieParameters`` of ``--vehicle``, or None when it was not given.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
    path = getattr(args, "vehicle", None)
    if path is None:
        return None  # the TOML reader is not even imported (a few ms of every start)
    from damperwatch.vehicle import load_vehicle

    return load_vehicle(path)


def register(subparsers) -> None:
    """Add the ``vehicle`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    p = subparsers.add_parser(
        "vehicle", help="print the vehicle-file template, or check a vehicle file",
        description="Vehicle files describe your bogie for --vehicle FILE.toml: TOML whose "
                    "keys are the BogieParameters names in SI units (e.g. m_b = 3100.0); keys "
                    "left out keep Table 1.  --template prints every key with its unit, "
                    "default and source; FILE.toml checks a file and prints the bogie it "
                    "describes.")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--template", action="store_true",
                       help="print the template (redirect it to a file and edit it)")
    group.add_argument("file", nargs="?", metavar="FILE.toml", help="vehicle file to check")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Print the template or the checked file's parameters; returns the exit status.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
    from damperwatch.simulators.parameters import BogieParameters
    from damperwatch.vehicle import load_vehicle, vehicle_template, vehicle_toml

    if args.template:
        print(vehicle_template(), end="")
        return 0
    params = load_vehicle(args.file)
    default = BogieParameters()
    changed = [k for k, v in params.to_dict().items() if v != getattr(default, k)]
    print(f"# {args.file}: {len(changed)} parameter(s) off Table 1"
          + (f" ({', '.join(changed)})" if changed else ""))
    print(vehicle_toml(params), end="")
    return 0
