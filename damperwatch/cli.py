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
import os
import signal
import sys

from damperwatch import __version__

__all__ = ["COMMANDS", "console_main", "main"]

#: Command modules, in the order the help lists them.
COMMANDS = (
    "simulate", "modes", "generate", "dataset", "train", "evaluate", "score", "trend", "demo",
    "reproduce", "vehicle", "calibrate",
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(commands: tuple[str, ...] = COMMANDS) -> argparse.ArgumentParser:
    """The parser, with every available command of ``commands`` registered.

    Parameters
    ----------
    commands : tuple of str
        Commands to register (default all: what ``damperwatch --help`` lists).
        ``main`` registers only the command a command line names (about 10 ms
        less start-up than all twelve), and all of them otherwise.
    """
    parser = _Parser(
        prog="damperwatch",
        description="Find failed primary-suspension dampers of a two-axle railway bogie: "
                    "simulate the bogie-track model, generate labelled datasets, train and "
                    "evaluate detectors, score recorded accelerations.",
        epilog="Run 'damperwatch COMMAND --help' for a command's options.")
    parser.add_argument("--version", action="version", version=f"damperwatch {__version__}")
    _add_verbosity(parser, argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in commands:
        module_name = f"damperwatch.commands.{name}"
        if importlib.util.find_spec(module_name) is None:
            continue
        importlib.import_module(module_name).register(sub)
    for command in _leaf_parsers(sub):  # also after the command: damperwatch X --quiet
        _add_verbosity(command, argparse.SUPPRESS)
    return parser


def _leaf_parsers(sub: argparse._SubParsersAction) -> list[argparse.ArgumentParser]:
    """The parsers that take options: commands, and the actions of ``dataset``."""
    leaves = []
    for parser in sub.choices.values():
        nested = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        leaves += _leaf_parsers(nested[0]) if nested else [parser]
    return leaves


def _add_verbosity(parser: argparse.ArgumentParser, default) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", dest="verbosity", action="store_const", const=-1,
                       default=default, help="print results and errors only (no progress, "
                                             "no notes)")
    group.add_argument("-v", "--verbose", dest="verbosity", action="store_const", const=1,
                       default=default, help="print debugging detail too")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 success, 2 user error).

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    _single_blas_thread(command)  # before the imports below load numpy
    from damperwatch import _lifeline
    from damperwatch.commands._common import move_positionals, setup_logging
    from damperwatch.exceptions import DamperwatchError

    _lifeline.release()  # a command line runs on its own, whoever started it
    # The named command's parser alone; everything for help, errors and a missing command.
    parser = build_parser((command,) if command in COMMANDS else COMMANDS)
    try:
        args = parser.parse_args(move_positionals(parser, argv))
    except SystemExit as exc:  # argparse exits on --help and on errors
        return int(exc.code or 0)
    setup_logging(getattr(args, "verbosity", 0))
    import logging

    logging.getLogger("damperwatch").debug(
        "damperwatch %s, Python %s, pid %d: %s", __version__, sys.version.split()[0],
        os.getpid(), " ".join(argv))
    try:
        code = int(args.run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at exit
        return code
    except BrokenPipeError:
        # The reader went away (``damperwatch dataset info X | head -n1``): stop
        # quietly, as a tool killed by SIGPIPE does.
        _silence_stdout()
        return 128 + signal.SIGPIPE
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


#: Commands whose process ends without the interpreter's teardown (see console_main).
QUICK_EXIT_COMMANDS = ("generate",)


def console_main(argv: list[str] | None = None) -> int:
    """The ``damperwatch`` console script: :func:`main`, then the exit.

    After ``generate`` (its file closed, its workers gone) the process ends
    with ``os._exit`` once stdout, stderr and the log handlers are flushed:
    the interpreter's teardown of numpy, h5py and the other modules (40-90 ms
    of CPU, after the last record and in series with everything) frees nothing
    the operating system does not free anyway.  Other commands, and ``main``
    called in-process, exit as usual.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    code = main(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    if command in QUICK_EXIT_COMMANDS:
        import logging

        logging.shutdown()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                code = code or 120  # what the interpreter's own failed flush at exit gives
        os._exit(code)
    return code


#: Commands whose every BLAS call is small: their process starts OpenBLAS with one thread.
SINGLE_BLAS_THREAD_COMMANDS = ("generate",)


def _single_blas_thread(command: str | None) -> None:
    """For ``generate``: one OpenBLAS thread, set before numpy is first imported.

    Its BLAS calls are thin products and 44 x 44 eigenproblems, which the
    simulator runs single-threaded anyway (``threadpoolctl``); starting the
    OpenBLAS thread pool with numpy costs about 60 ms of the command's start-up
    (a quarter of its imports) for nothing.  A value the user set is kept, and a
    caller that has already imported numpy (``main`` called in-process) is left
    alone: its environment is not ours to change.
    """
    if "numpy" in sys.modules:
        return
    if command in SINGLE_BLAS_THREAD_COMMANDS:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush stays quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(console_main())
