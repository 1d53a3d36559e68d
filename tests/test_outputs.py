"""Outputs are whole or absent, never clobbered without --overwrite, never an input;
multi-file outputs appear at once; killed runs leave nothing that looks finished."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from damperwatch.atomic import atomic_folder, check_not_input, file_lock, remove_stale
from damperwatch.cli import main
from damperwatch.commands.evaluate import EVALUATION_FILES
from damperwatch.exceptions import DamperwatchError


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temporaries_of_dead_writers_are_removed_live_ones_kept(tmp_path):
    target = tmp_path / "out.csv"
    dead = tmp_path / f".out.csv.{_dead_pid()}.abc123.part"
    live = tmp_path / f".out.csv.{os.getpid()}.def456.part"
    other = tmp_path / f".other.csv.{_dead_pid()}.abc123.part"
    folder = tmp_path / f".out.csv.{_dead_pid()}.xyz.tmp"
    for p in (dead, live, other):
        p.write_text("x")
    folder.mkdir()
    (folder / "f").write_text("x")
    # Earlier versions named no pid: theirs go once an hour old, not before.
    legacy_old = tmp_path / ".out.csv.k2j4x9_a.part"
    legacy_new = tmp_path / ".out.csv.q8w7e6r5.part"
    for p in (legacy_old, legacy_new):
        p.write_text("x")
    os.utime(legacy_old, (time.time() - 7200, time.time() - 7200))
    removed = remove_stale(target)
    assert sorted(removed) == sorted([dead, folder, legacy_old])
    assert live.exists() and other.exists() and legacy_new.exists()


def test_atomic_folder_publishes_all_files_at_once_or_none(tmp_path):
    dest = tmp_path / "eval"
    with pytest.raises(RuntimeError), atomic_folder(dest, marker="a.json") as staged:
        (staged / "a.json").write_text("{}")
        raise RuntimeError("killed")
    assert not dest.exists() and list(tmp_path.iterdir()) == []
    with atomic_folder(dest, marker="a.json") as staged:
        (staged / "a.json").write_text("new")
        (staged / "b.png").write_text("new")
    assert sorted(p.name for p in dest.iterdir()) == ["a.json", "b.png"]
    # Into an existing folder: other files stay, ours are replaced.
    (dest / "mine.txt").write_text("keep")
    with atomic_folder(dest, marker="a.json") as staged:
        (staged / "a.json").write_text("newer")
        (staged / "b.png").write_text("newer")
    assert (dest / "a.json").read_text() == "newer" and (dest / "mine.txt").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eval"]


def test_an_output_that_is_an_input_is_refused_by_any_name(tmp_path):
    data = tmp_path / "x.h5"
    data.write_text("data")
    os.link(data, tmp_path / "hard.h5")
    (tmp_path / "soft.h5").symlink_to(data)
    for name in ("x.h5", "hard.h5", "soft.h5", "./sub/../x.h5"):
        (tmp_path / "sub").mkdir(exist_ok=True)
        with pytest.raises(DamperwatchError, match="is the input"):
            check_not_input(tmp_path / name, [data])
    check_not_input(tmp_path / "y.h5", [data])


@pytest.mark.parametrize("argv", [
    ["dataset", "export", "{data}", "--index", "0", "-o", "{data}", "--overwrite"],
    ["train", "{data}", "--detector", "rms", "-o", "{data}", "--overwrite"],
])
def test_commands_refuse_to_write_over_their_input(argv, tiny_copy, capsys):
    before = tiny_copy.read_bytes()
    assert main([a.format(data=tiny_copy) for a in argv]) == 2
    assert "is the input" in capsys.readouterr().err
    assert tiny_copy.read_bytes() == before


def test_simulate_does_not_overwrite_without_the_option(tmp_path, capsys):
    out = tmp_path / "model.skops"
    out.write_text("precious")
    base = ["simulate", "--length", "400", "--speed", "160", "--fs", "200", "-o", str(out)]
    assert main(base) == 2
    assert "--overwrite" in capsys.readouterr().err and out.read_text() == "precious"
    assert main([*base, "--overwrite"]) == 0
    assert next(ln for ln in out.read_text().splitlines() if not ln.startswith("#")).startswith(
        "time_s,B,B11")  # after the "# key: value" metadata lines


@pytest.mark.parametrize("existing", EVALUATION_FILES)
def test_evaluate_checks_every_output_up_front(existing, tiny_dataset, tmp_path, capsys):
    out = tmp_path / "ev"
    out.mkdir()
    (out / existing).write_text("old")
    assert main(["evaluate", str(tiny_dataset), "--detector", "rms", "-o", str(out)]) == 2
    assert existing in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == [existing] and (out / existing).read_text() == "old"


def test_evaluate_writes_exactly_its_declared_files(tiny_dataset, tmp_path):
    out = tmp_path / "ev"
    assert main(["evaluate", str(tiny_dataset), "--detector", "rms", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(EVALUATION_FILES)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ev"]


def test_a_locked_output_is_refused_and_the_lock_dies_with_its_holder(tmp_path, capsys):
    out = tmp_path / "g.h5"
    with file_lock(out):
        assert main(["generate", "-o", str(out), "--dampers", "21", "--levels", "0",
                     "--speeds", "160", "--length", "400", "--realisations", "1",
                     "--jobs", "1"]) == 2
        assert "another process" in capsys.readouterr().err
    assert not out.exists()
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from damperwatch.atomic import file_lock
            with file_lock({str(out)!r}):
                print("held", flush=True)
                time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DamperwatchError, match=f"pid {holder.pid}"), file_lock(out):
            pass
    finally:
        holder.kill()
        holder.wait()
    with file_lock(out):  # free again once the holder is dead
        pass


# ------------------------------------------------------------------ kill tests
_SLOW_PUBLISH = """
import os, sys, time
import damperwatch.atomic as atomic
_replace, _rename = os.replace, os.rename
def slow(fn):
    def step(a, b):
        fn(a, b)
        print("moved", str(b), flush=True)
        time.sleep(0.2)
    return step
class _os:
    def __getattr__(self, name):
        return getattr(os, name)
    replace = staticmethod(slow(_replace))
    rename = staticmethod(slow(_rename))
atomic.os = _os()
"""


def _run_and_kill(code: str, after: int, timeout: float = 120.0, counts=None) -> list[str]:
    """Run ``code``; SIGKILL it after its ``after``-th counted "moved" line.

    ``counts(destination)`` says which moves count (default all); returns the lines read.
    """
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    lines, moved = [], 0
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if line.startswith("moved") and (counts is None or counts(line.split(" ", 1)[1])):
                moved += 1
            if moved >= after:
                os.kill(proc.pid, signal.SIGKILL)
                break
    finally:
        proc.kill()
        proc.wait()
    return lines


def _evaluation_looks_finished(folder) -> bool:
    return (folder / "evaluation.json").exists()


@pytest.fixture(scope="module")
def old_evaluation(tiny_dataset, tmp_path_factory):
    """A finished evaluation folder of ``tiny_dataset`` (copy it before changing it)."""
    out = tmp_path_factory.mktemp("old") / "ev"
    assert main(["evaluate", str(tiny_dataset), "--detector", "rms", "-o", str(out)]) == 0
    return out


@pytest.mark.parametrize("after", [0, 1, 3])
def test_evaluate_killed_over_an_old_run_never_mixes_runs_in_a_finished_looking_folder(
        after, tiny_dataset, old_evaluation, tmp_path):
    import shutil

    out = tmp_path / "ev"
    shutil.copytree(old_evaluation, out)
    old = {p.name: p.read_bytes() for p in out.iterdir()}
    code = _SLOW_PUBLISH + textwrap.dedent(f"""
        from damperwatch.cli import main
        sys.exit(main(["evaluate", {str(tiny_dataset)!r}, "--detector", "rms", "-o",
                       {str(out)!r}, "--overwrite", "--max-records", "1"]))
    """)

    def publishing(destination: str) -> bool:
        # Moves into the output folder or out of it (the old marker), not the writes
        # inside the staging folder.
        return destination.startswith(str(out) + os.sep) or ".replaced." in destination

    if after == 0:  # killed while still writing into the staging folder
        lines = _run_and_kill(code, 2)
        assert not any(publishing(line.split(" ", 1)[1]) for line in lines if "moved" in line)
        assert {p.name: p.read_bytes() for p in out.iterdir()} == old
    else:  # killed while publishing: the old marker went first, so it does not look finished
        lines = _run_and_kill(code, after, counts=publishing)
        assert sum(line.startswith("moved") and publishing(line.split(" ", 1)[1])
                   for line in lines) == after
        assert not _evaluation_looks_finished(out)
    assert any(p.name.endswith(".tmp") for p in tmp_path.iterdir())  # the killed run's
    if after != 1:
        return
    # The next run cleans the stale staging folder and completes.
    assert main(["evaluate", str(tiny_dataset), "--detector", "rms", "-o", str(out),
                 "--overwrite", "--max-records", "1"]) == 0
    assert json.loads((out / "evaluation.json").read_text())["n_records"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ev"]
    assert sorted(p.name for p in out.iterdir()) == sorted(EVALUATION_FILES)


_STUB_REPRODUCTION = """
import damperwatch.experiments as experiments
class _Result:
    n_records, elapsed = 1, 0.0
    def write(self, folder):
        names = ["figure6.png", "figure7.png", "table3.csv", "report.md"]
        for name in names:
            (folder / name).write_text(name)
        return [str(folder / n) for n in names]
experiments.reproduce = lambda settings: _Result()
"""


@pytest.mark.parametrize("after", [1, 3])
def test_reproduce_killed_while_publishing_leaves_no_old_report_beside_new_figures(
        after, tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    for name in ("figure6.png", "figure7.png", "table3.csv", "report.md"):
        (out / name).write_text("old")
    code = _SLOW_PUBLISH + _STUB_REPRODUCTION + textwrap.dedent(f"""
        from damperwatch.cli import main
        sys.exit(main(["reproduce", "--quick", "-o", {str(out)!r}, "--overwrite"]))
    """)
    lines = _run_and_kill(code, after, counts=lambda d: d.startswith(str(out) + os.sep)
                          or ".replaced." in d)
    assert sum(line.startswith("moved") for line in lines) >= after
    # The old report went first and the new one comes last: a folder with old and
    # new figures mixed has no report.md.
    assert not (out / "report.md").exists()


def test_reproduce_refuses_a_folder_that_is_not_empty(tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.md").write_text("old")
    assert main(["reproduce", "--quick", "-o", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err and (out / "report.md").read_text() == "old"


def test_generate_overwrite_killed_keeps_the_old_file_whole(tiny_copy, tmp_path):
    before = tiny_copy.read_bytes()
    argv = ["generate", "-o", str(tiny_copy), "--dampers", "21", "--levels", "0.4", "0",
            "--speeds", "140", "160", "--length", "1500", "--realisations", "60", "--jobs", "1",
            "--overwrite", "--no-progress"]
    proc = subprocess.Popen([sys.executable, "-m", "damperwatch.cli", *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        for line in proc.stdout:
            if line.startswith("size:"):
                break
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert tiny_copy.read_bytes() == before
    assert list(tmp_path.glob(".tiny.h5.*.part")), "the kill came after the run finished"
    from damperwatch.datasets import open_dataset

    with open_dataset(tiny_copy) as ds:
        assert ds.complete
    # The next run removes the killed run's part file.
    assert main(["dataset", "info", str(tiny_copy)]) == 0
    assert main(["generate", "-o", str(tiny_copy), "--dampers", "21", "--levels", "0",
                 "--speeds", "160", "--length", "400", "--realisations", "1", "--jobs", "1",
                 "--overwrite"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == \
        ["tiny.h5"]


def test_demo_checks_all_its_outputs_before_any_work(tmp_path, capsys):
    out = tmp_path / "demo"
    (out / "evaluation").mkdir(parents=True)
    (out / "evaluation" / "confusion.png").write_text("old")
    started = time.perf_counter()
    assert main(["demo", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "confusion.png" in err and "--overwrite" in err
    assert time.perf_counter() - started < 30  # refused before generating anything
    assert [p.name for p in out.rglob("*")] == ["evaluation", "confusion.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]
