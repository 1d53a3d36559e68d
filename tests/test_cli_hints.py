"""Every ``--option`` that an error message or hint of the package names exists.

The messages are found in the source: string constants (f-string parts too)
inside ``raise`` statements and ``parser.error(...)`` calls.  A message in
``damperwatch/commands/NAME.py`` must name an option of command NAME; any
other module's message an option of some command.
"""

from __future__ import annotations

import argparse
import ast
import re
from pathlib import Path

import pytest

import damperwatch
from damperwatch.cli import build_parser

PACKAGE = Path(damperwatch.__file__).parent
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _options(parser: argparse.ArgumentParser) -> set[str]:
    found = set()
    for action in parser._actions:
        found.update(s for s in action.option_strings if s.startswith("--"))
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found |= _options(sub)
    return found


def _command_options() -> dict[str, set[str]]:
    parser = build_parser()
    top = {s for a in parser._actions for s in a.option_strings if s.startswith("--")}
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return {name: _options(p) | top for name, p in sub.choices.items()}


def _message_strings(tree: ast.AST):
    for node in ast.walk(tree):
        is_error_call = isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
            and node.func.attr == "error"
        if isinstance(node, ast.Raise) or is_error_call:
            for sub in ast.walk(node):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                    yield sub.lineno, sub.value


def _hints():
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for lineno, text in _message_strings(tree):
            for option in OPTION.findall(text):
                yield path.relative_to(PACKAGE.parent), lineno, option


HINTS = list(_hints())


def test_the_scan_finds_hints():
    # The scan works: known hints are among those found.
    assert any(o == "--overwrite" for _, _, o in HINTS)
    assert any(o == "--model" for _, _, o in HINTS)


@pytest.mark.parametrize("where, lineno, option", HINTS,
                         ids=[f"{w}:{n}:{o}" for w, n, o in HINTS])
def test_hint_names_an_existing_option(where, lineno, option):
    commands = _command_options()
    command = where.stem if where.parent.name == "commands" else None
    if command in commands:
        assert option in commands[command], f"{where}:{lineno} names {option}, which " \
                                            f"damperwatch {command} does not have"
    else:
        assert any(option in opts for opts in commands.values()), \
            f"{where}:{lineno} names {option}, which no command has"
