"""Argument helpers shared by several commands."""

from __future__ import annotations

import argparse
import math

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.dofs import CORNERS
from damperwatch.simulators.parameters import DamperState
from damperwatch.simulators.track import QUALITY_SIGMA, SYNTHESES, TrackSettings

__all__ = ["INPUT_OPTIONS", "LOGGER_NAME", "SIGMA_MM_RANGE", "ListAction", "add_damper_arguments",
           "add_track_arguments", "check_mm", "components_type", "damper_from_args",
           "input_paths", "jobs_type", "move_positionals", "nonnegative_int", "note",
           "parse_corner_value", "positive_int", "progress_bar", "seed_type", "setup_logging",
           "split_list", "track_from_args"]


def parse_corner_value(text: str) -> tuple[str, float]:
    """Parse ``"JK=FRACTION"`` (e.g. ``"21=0.4"``) into ``("21", 0.4)``.

    Parameters
    ----------
    text : str
        The option's value.
    """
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
    """``--damper JK=FRACTION`` and ``--spring JK=FRACTION`` (repeatable).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser.
    """
    parser.add_argument("--damper", action="append", type=parse_corner_value, default=[],
                        metavar="JK=FRACTION",
                        help="remaining damping of corner JK as a fraction of c_b "
                             "(repeatable; e.g. --damper 21=0.4); default: all healthy")
    parser.add_argument("--spring", action="append", type=parse_corner_value, default=[],
                        metavar="JK=FRACTION",
                        help="spring stiffness of corner JK as a fraction of k_b (repeatable)")


def damper_from_args(args: argparse.Namespace) -> DamperState:
    """The damper state described by ``--damper`` / ``--spring``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
    return DamperState(dict(args.damper), dict(args.spring))


def add_track_arguments(parser: argparse.ArgumentParser) -> None:
    """Track options: length, quality or sigma, synthesis, cross-level, seed.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser.
    """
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
    parser.add_argument("--seed", type=seed_type, default=0, metavar="N",
                        help="seed of the track synthesis (default 0)")


def track_from_args(args: argparse.Namespace) -> TrackSettings:
    """The track settings described by the track options (mm converted to m).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    """
    if args.sigma is not None:
        sigma = check_mm("--sigma", args.sigma) * 1e-3
    else:
        sigma = QUALITY_SIGMA[args.quality or "QN1"]
    if args.seed is not None and args.seed < 0:
        raise ParameterError(f"--seed must be a non-negative integer, got {args.seed}")
    return TrackSettings(length=args.length, sigma=sigma, synthesis=args.synthesis,
                         cross_level_sigma=check_mm("--cross-level", args.cross_level,
                                                    zero_ok=True) * 1e-3)


# ------------------------------------------------------------------ argument types
def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def jobs_type(text: str) -> int:
    """argparse type of ``--jobs``: a positive integer or -1 (all cores).

    Parameters
    ----------
    text : str
        The option's value.
    """
    value = _integer(text)
    if value == 0 or value < -1:
        raise argparse.ArgumentTypeError(
            f"must be a positive number of worker processes or -1 (all cores), got {value}")
    return value


def seed_type(text: str) -> int:
    """argparse type of ``--seed``: an integer >= 0.

    Parameters
    ----------
    text : str
        The option's value.
    """
    return nonnegative_int(text)


def positive_int(text: str) -> int:
    """argparse type of a count: an integer >= 1.

    Parameters
    ----------
    text : str
        The option's value.
    """
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def components_type(text: str) -> int | None:
    """argparse type of ``--track-components``: an integer >= 2, or ``auto`` (None).

    Parameters
    ----------
    text : str
        The option's value.
    """
    if text.strip().lower() == "auto":
        return None
    value = _integer(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be an integer >= 2 or 'auto', got {value}")
    return value


def nonnegative_int(text: str) -> int:
    """argparse type of a count that may be 0: an integer >= 0.

    Parameters
    ----------
    text : str
        The option's value.
    """
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


#: Plausible range of a track irregularity's standard deviation given in mm:
#: below it the value was most likely given in metres.
SIGMA_MM_RANGE = (0.05, 50.0)


def check_mm(option: str, value: float, zero_ok: bool = False) -> float:
    """Refuse a length in mm that is not a track irregularity (metres given?).

    Parameters
    ----------
    option : str
        The option's name, for the message (e.g. ``"--sigma"``).
    value : float
        The value given [mm].
    zero_ok : bool
        Accept 0 (e.g. no cross-level).

    Returns
    -------
    float
        ``value``, unchanged.
    """
    low, high = SIGMA_MM_RANGE
    if zero_ok and value == 0:
        return value
    if not (math.isfinite(value) and low <= value <= high):
        hint = (f"; it looks like metres: give {value * 1e3:g}" if 0 < value < low
                and value * 1e3 >= low else "")
        raise ParameterError(f"{option} is in mm and must be in [{low:g}, {high:g}] mm "
                             f"(UIC 518 track is 1-3 mm), got {value:g}{hint}")
    return value


# ------------------------------------------------------------------ list options
class ListAction(argparse.Action):
    """A list option that takes values separated by spaces, commas or both.

    ``--points B21 B22``, ``--points B21,B22`` and ``--points B21, B22`` all
    give ``["B21", "B22"]``.  With ``vocabulary``, each value must be one of it.

    Parameters
    ----------
    option_strings : list of str
        The option's names (argparse).
    dest : str
        Attribute of the namespace (argparse).
    vocabulary : sequence of str, optional
        The allowed values.
    item_type : callable, optional
        Conversion of each value (e.g. ``float``).
    **kwargs
        Other ``add_argument`` keywords; ``nargs`` defaults to ``"+"``.
    """

    def __init__(self, option_strings, dest, vocabulary=None, item_type=None, **kwargs):
        kwargs.setdefault("nargs", "+")
        self.type_ = item_type
        self.vocabulary = tuple(vocabulary) if vocabulary is not None else None
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        items = split_list(values)
        if not items and self.nargs != "*":
            parser.error(f"argument {option_string}: give at least one value")
        if self.vocabulary is not None:
            bad = [v for v in items if v not in self.vocabulary]
            if bad:
                parser.error(f"argument {option_string}: {bad[0]!r} is not one of "
                             f"{', '.join(self.vocabulary)}")
        if self.type_ is not None:
            try:
                items = [self.type_(v) for v in items]
            except (ValueError, argparse.ArgumentTypeError) as exc:
                parser.error(f"argument {option_string}: {exc}")
        setattr(namespace, self.dest, items)


def split_list(values) -> list[str]:
    """``["B21,B22", "B11"]`` or ``"B21, B22"`` -> a flat list of stripped items.

    Parameters
    ----------
    values : str or sequence of str
        Tokens as the command line gave them.
    """
    if values is None:
        return []
    if isinstance(values, str):
        values = [values]
    return [t.strip() for v in values for t in str(v).split(",") if t.strip()]


def _looks_like_path(token: str) -> bool:
    import os

    return "." in token or "/" in token or os.sep in token or os.path.exists(token)


def move_positionals(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """Move file names a list option swallowed (``--points B21 rec.csv``) before it.

    A list option takes every following token up to the next option, so
    ``score --points B21,B22 rec.csv`` would take the file for a point.  For
    list options with a vocabulary, a following token outside it that looks
    like a path is moved to just after the command name, where argparse reads
    it as the positional it is.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The top-level parser (with its subcommands).
    argv : list of str
        Arguments without the program name.
    """
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)),
               None)
    start = next((i for i, t in enumerate(argv) if sub and t in sub.choices), None)
    if start is None:
        return list(argv)
    vocab = {s: a.vocabulary for a in sub.choices[argv[start]]._actions
             if isinstance(a, ListAction) and a.vocabulary for s in a.option_strings}
    if not vocab:
        return list(argv)
    kept, moved, current = [], [], None
    for token in argv[start + 1:]:
        if token.startswith("-"):
            current = vocab.get(token.split("=")[0])
            kept.append(token)
        elif current is not None and not all(t in current for t in split_list(token)) \
                and _looks_like_path(token):
            moved.append(token)
        else:
            kept.append(token)
    return [*argv[:start + 1], *moved, *kept]


# ------------------------------------------------------------------ messages
#: Logger of the command line; ``--quiet`` / ``--verbose`` set its level.
LOGGER_NAME = "damperwatch"


def setup_logging(verbosity: int = 0, stream=None) -> None:
    """Send damperwatch's log and warnings to stderr in plain words.

    ``verbosity`` -1 (``--quiet``): warnings and errors only; 0: progress
    messages too; 1 (``--verbose``): debugging detail.  Each distinct warning
    is shown once, as ``damperwatch: warning: TEXT``, without the source path
    and line that :mod:`warnings` would print.

    Parameters
    ----------
    verbosity : int
        -1, 0 or 1.
    stream : file-like, optional
        Where to write (default ``sys.stderr`` at the time of each message).
    """
    import logging
    import sys
    import warnings

    class _Stderr(logging.StreamHandler):
        @property
        def stream(self):
            return stream or sys.stderr

        @stream.setter
        def stream(self, value):
            pass

    logger = logging.getLogger(LOGGER_NAME)
    for handler in list(logger.handlers):
        logger.removeHandler(handler)
    handler = _Stderr()
    handler.setFormatter(logging.Formatter("damperwatch: %(message)s"))
    logger.addHandler(handler)
    logger.propagate = False
    logger.setLevel({-1: logging.WARNING, 0: logging.INFO}.get(verbosity, logging.DEBUG))
    seen: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = str(message).strip()
        if text in seen:
            return
        seen.add(text)
        logger.warning("warning: %s", text)

    warnings.showwarning = show
    warnings.simplefilter("default")


def progress_bar(total: int, description: str):
    """A tqdm bar on stderr, shown only on a terminal and unless ``--quiet``.

    Parameters
    ----------
    total : int
        Number of steps.
    description : str
        Its label.
    """
    import logging
    import sys

    from tqdm.auto import tqdm

    quiet = logging.getLogger(LOGGER_NAME).getEffectiveLevel() > logging.INFO
    return tqdm(total=total, desc=description, unit="record", leave=False,
                disable=quiet or not sys.stderr.isatty(), file=sys.stderr)


def note(text: str) -> None:
    """Print a progress note or a "wrote FILE" line on stdout, unless ``--quiet``.

    Results (tables, verdicts) are printed as they are; notes say what is
    being done and they are what ``--quiet`` leaves out.

    Parameters
    ----------
    text : str
        The line.
    """
    import logging

    if logging.getLogger(LOGGER_NAME).getEffectiveLevel() <= logging.INFO:
        print(text, flush=True)


#: Options whose values are input files (positional or not).
INPUT_OPTIONS = ("dataset", "file", "files", "model", "vehicle", "speed_profile")


def input_paths(args: argparse.Namespace) -> list[str]:
    """The input files named on a command line, which no output may overwrite.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options; the values of :data:`INPUT_OPTIONS` that name
        existing files are returned.
    """
    import os

    found = []
    for name in INPUT_OPTIONS:
        value = getattr(args, name, None)
        for item in value if isinstance(value, (list, tuple)) else [value]:
            if isinstance(item, (str, os.PathLike)) and os.path.isfile(item):
                found.append(str(item))
    return found
