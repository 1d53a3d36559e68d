"""Command-line entry point: ``damperwatch <command> ...``.

Each command lives in its own module of :mod:`damperwatch.commands` with a
``register(subparsers)`` function that adds its parser and sets ``run``
(``run(args) -> int``).  Modules are imported only when needed.  User errors
(:class:`~damperwatch.exceptions.DamperwatchError`, bad options, unwritable
paths) print one line to stderr and exit 2, with no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from damperwatch import __version__

__all__ = ["COMMANDS", "main"]

#: Command modules, in the order the help lists them.
COMMANDS = (
    "simulate", "modes", "generate", "dataset", "train", "evaluate", "score", "trend", "demo",
    "reproduce",
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full parser, with every available command registered."""
    parser = _Parser(
        prog="damperwatch",
        description="Find failed primary-suspension dampers of a two-axle railway bogie: "
                    "simulate the bogie-track model, generate labelled datasets, train and "
                    "evaluate detectors, score recorded accelerations.",
        epilog="Run 'damperwatch COMMAND --help' for a command's options.")
    parser.add_argument("--version", action="version", version=f"damperwatch {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        module_name = f"damperwatch.commands.{name}"
        if importlib.util.find_spec(module_name) is None:
            continue
        importlib.import_module(module_name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 success, 2 user error).

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.
    """
    from damperwatch.exceptions import DamperwatchError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits on --help and on errors
        return int(exc.code or 0)
    try:
        return int(args.run(args) or 0)
    except DamperwatchError as exc:
        print(f"damperwatch {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        name = exc.filename or ""
        print(f"damperwatch {args.command}: error: {exc.strerror or exc} {name}".rstrip(),
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"damperwatch {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
