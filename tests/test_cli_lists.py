"""One list syntax: every list option takes values separated by spaces, commas or both."""

import pytest

from damperwatch.cli import build_parser
from damperwatch.commands._common import move_positionals


def _parse(argv):
    parser = build_parser()
    return parser.parse_args(move_positionals(parser, argv))


@pytest.mark.parametrize("argv", [
    ["score", "rec.csv", "--speed", "100", "--points", "B21", "B22"],
    ["score", "rec.csv", "--speed", "100", "--points", "B21,B22"],
    ["score", "rec.csv", "--speed", "100", "--points", "B21,", "B22"],
    ["score", "--points", "B21,B22", "rec.csv", "--speed", "100"],
    ["score", "--points", "B21", "B22", "rec.csv", "--speed", "100"],
])
def test_points_either_way_and_before_the_files(argv):
    args = _parse(argv)
    assert args.points == ["B21", "B22"] and args.files == ["rec.csv"]


@pytest.mark.parametrize("option, values, expected", [
    ("--channels", ["B11,B22"], ["B11", "B22"]),
    ("--channels", ["B11", "B22"], ["B11", "B22"]),
    ("--dampers", ["11,21"], ["11", "21"]),
    ("--levels", ["0.4,0"], [0.4, 0.0]),
    ("--levels", ["0.4", "0"], [0.4, 0.0]),
    ("--speeds", ["80,120"], ["80", "120"]),
    ("--synthesis", ["paper,gaussian"], ["paper", "gaussian"]),
])
def test_generate_lists(option, values, expected):
    args = _parse(["generate", "-o", "x.h5", option, *values])
    assert getattr(args, option[2:].replace("-", "_")) == expected


def test_evaluate_detectors_either_way():
    for argv in (["evaluate", "d.h5", "--detector", "rms", "kalman"],
                 ["evaluate", "d.h5", "--detector", "rms,kalman"],
                 ["evaluate", "--detector", "rms,kalman", "d.h5"]):
        args = _parse(argv)
        assert args.detector == ["rms", "kalman"] and args.dataset == "d.h5"


def test_an_unknown_value_is_named_not_taken_for_a_file():
    with pytest.raises(SystemExit):
        _parse(["score", "--points", "B21", "B33", "rec.csv", "--speed", "100"])
