"""Start-up of ``damperwatch generate``: what the command sets up before numpy loads."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

_PROBE = """
import os, sys
from damperwatch import cli
cli._single_blas_thread(next((a for a in sys.argv[1:] if not a.startswith("-")), None))
print(os.environ.get("OPENBLAS_NUM_THREADS", "unset"))
"""


def _probe(args: list[str], **env: str) -> str:
    clean = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", _PROBE, *args], env={**clean, **env},
                         capture_output=True, text=True, check=True)
    return out.stdout.strip()


@pytest.mark.parametrize(("args", "expected"), [
    (["generate", "-o", "d.h5"], "1"),
    (["-q", "generate", "-o", "d.h5"], "1"),
    (["train", "d.h5"], "unset"),   # scikit-learn may use BLAS threads
    (["modes"], "unset"),
])
def test_generate_starts_openblas_with_one_thread(args, expected):
    assert _probe(args) == expected


def test_a_users_setting_is_kept():
    assert _probe(["generate", "-o", "d.h5"], OPENBLAS_NUM_THREADS="2") == "2"


def test_an_in_process_caller_with_numpy_loaded_keeps_its_environment(monkeypatch):
    from damperwatch import cli

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    assert "numpy" in sys.modules  # pytest's conftest imports it
    cli._single_blas_thread("generate")
    assert "OPENBLAS_NUM_THREADS" not in os.environ


def test_a_command_line_registers_only_its_command(monkeypatch, tmp_path):
    from damperwatch import cli

    seen = []
    build = cli.build_parser

    def spy(commands=cli.COMMANDS):
        seen.append(commands)
        return build(commands)

    monkeypatch.setattr(cli, "build_parser", spy)
    assert cli.main(["generate", "--help"]) == 0
    assert cli.main(["-q", "modes", "--help"]) == 0
    assert cli.main(["--help"]) == 0
    assert cli.main(["genrate", "-o", str(tmp_path / "x.h5")]) == 2  # a typo: all choices
    assert seen == [("generate",), ("modes",), cli.COMMANDS, cli.COMMANDS]


_CONSOLE = "import sys; from damperwatch.cli import console_main; sys.exit(console_main())"


def _console(args: list[str], cwd) -> subprocess.CompletedProcess:
    # Block-buffered stdout, as a pipe has it by default: only a flush gets it out.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    return subprocess.run([sys.executable, "-c", _CONSOLE, *args], cwd=cwd, env=env,
                          capture_output=True, text=True)


def test_the_console_scripts_quick_exit_keeps_the_output_the_file_and_the_codes(tmp_path):
    args = ["generate", "-o", "d.h5", "--speeds", "160", "--realisations", "1", "--length",
            "800", "--no-progress", "--dampers", "11", "--levels", "0", "--healthy-repeats",
            "1"]
    done = _console(args, tmp_path)
    assert done.returncode == 0, done.stderr
    # The last lines, printed just before os._exit, are all there (a pipe, not a tty).
    assert done.stdout.rstrip().splitlines()[-1] == "records per failed damper: 11 1, none 1"
    from damperwatch.datasets.store import open_dataset

    with open_dataset(tmp_path / "d.h5") as ds:  # complete, closed, readable
        assert len(ds) == 2
    bad = _console([*args, "--seed", "1", "--jobs", "1"], tmp_path)  # other settings
    assert bad.returncode == 2
    assert bad.stderr.strip().startswith("damperwatch generate: error:")
