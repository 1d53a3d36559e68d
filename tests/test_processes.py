"""Processes and pipes: workers die with their parent; a closed pipe ends quietly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _children(pid: int) -> set[int]:
    """Pids of the live processes whose parent is ``pid`` (from /proc)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.add(int(entry.name))
    return found


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_generate_workers_die_when_the_parent_is_killed(tmp_path):
    out = tmp_path / "big.h5"
    proc = subprocess.Popen(
        [sys.executable, "-m", "damperwatch.cli", "generate", "-o", str(out), "--jobs", "2",
         "--speeds", "100", "--length", "3000", "--realisations", "40", "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        for line in proc.stdout:
            if line.startswith("size:"):
                break
        deadline = time.monotonic() + 60
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 2:
            # Forked workers (Linux) or loky processes, whichever the generator starts.
            workers = {p for p in _children(proc.pid) if "resource_tracker" not in _cmdline(p)}
            time.sleep(0.2)
        assert len(workers) >= 2, "the workers did not start"
        workers |= _children(proc.pid)  # and the resource trackers
        time.sleep(2.0)  # the workers are computing records
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.2)
        left = [p for p in workers if _alive(p)]
    finally:
        proc.kill()
        proc.wait()
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"{len(left)} worker(s) outlived their killed parent"


def test_a_closed_pipe_ends_quietly(tiny_dataset):
    proc = subprocess.Popen([sys.executable, "-m", "damperwatch.cli", "dataset", "info",
                             str(tiny_dataset)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader goes away at once, like head -n1 after its line
    err = proc.stderr.read().decode()
    proc.wait()
    assert err == "" and proc.returncode == 128 + signal.SIGPIPE


def test_generate_prints_its_size_first(tmp_path, capsys):
    from damperwatch.cli import main

    assert main(["generate", "-o", str(tmp_path / "g.h5"), "--dampers", "21", "--levels", "0",
                 "--speeds", "160", "--length", "400", "--realisations", "1", "--jobs", "1",
                 "--healthy-repeats", "1"]) == 0
    out = capsys.readouterr().out
    # 2 records x 5 channels x 4501 samples (400 m at 160 km/h, 500 Hz) x 4 bytes
    assert "size: 2 records, up to 0.00018 GB before compression" in out


def test_generate_refuses_a_run_bigger_than_the_free_disk(tmp_path, capsys, monkeypatch):
    import shutil
    from collections import namedtuple

    from damperwatch.cli import main

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**9, 10**9 - 10**5, 10**5))
    assert main(["generate", "-o", str(tmp_path / "g.h5"), "--dampers", "21", "--levels", "0",
                 "--speeds", "160", "--length", "400", "--realisations", "1", "--jobs", "1",
                 "--healthy-repeats", "1"]) == 2
    err = capsys.readouterr().err
    assert "need up to 0.00018 GB" in err and "0.0001 GB free" in err
    assert not (tmp_path / "g.h5").exists()


def test_warnings_are_shown_once_in_plain_words(capsys):
    import warnings

    from damperwatch.commands._common import setup_logging

    setup_logging(0)
    for _ in range(3):
        warnings.warn("speed 250 km/h is outside the training range", UserWarning, stacklevel=1)
    err = capsys.readouterr().err
    assert err == "damperwatch: warning: speed 250 km/h is outside the training range\n"


def test_quiet_hides_notes_but_not_results(tiny_dataset, capsys):
    import logging

    from damperwatch.cli import main

    assert main(["--quiet", "dataset", "info", str(tiny_dataset)]) == 0
    assert "complete" in capsys.readouterr().out
    assert logging.getLogger("damperwatch").level == logging.WARNING
    assert main(["dataset", "info", str(tiny_dataset), "--verbose"]) == 0
    assert logging.getLogger("damperwatch").level == logging.DEBUG
    main(["dataset", "info", str(tiny_dataset)])
    assert logging.getLogger("damperwatch").level == logging.INFO


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_forked_workers_die_with_their_parent_too(tmp_path):
    # A parent that forks a worker (multiprocessing's fork start method), then is killed.
    code = (
        "import multiprocessing as mp, time\n"
        "import damperwatch.cli as cli\n"
        "from damperwatch import _lifeline\n"
        "_lifeline.release()  # as a command line does\n"
        "def work():\n"
        "    time.sleep(60)\n"
        "p = mp.get_context('fork').Process(target=work)\n"
        "p.start()\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(proc.stdout.readline())
        assert _alive(worker)
        time.sleep(0.3)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and _alive(worker):
            time.sleep(0.1)
        left = _alive(worker)
    finally:
        proc.kill()
        proc.wait()
    if left:
        os.kill(worker, signal.SIGKILL)
    assert not left, "the forked worker outlived its killed parent"


def test_quiet_leaves_out_the_notes_and_keeps_the_results(tmp_path, capsys):
    from damperwatch.cli import main

    base = ["simulate", "--length", "400", "--speed", "160", "--fs", "200"]
    assert main([*base, "-o", str(tmp_path / "a.csv")]) == 0
    loud = capsys.readouterr().out
    assert main([*base, "-o", str(tmp_path / "b.csv"), "--quiet"]) == 0
    quiet = capsys.readouterr().out
    assert "wrote" in loud and "wrote" not in quiet
    assert "B22" in quiet and (tmp_path / "b.csv").exists()  # the table and the file remain


def test_a_worker_whose_parent_died_before_it_started_exits_and_a_program_does_not():
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    env = dict(os.environ, DAMPERWATCH_PARENT_PID=str(dead.pid))
    worker = subprocess.run(
        [sys.executable, "-c", "import multiprocessing as mp\n"
         "mp.current_process().name = 'LokyProcess-1'\nimport damperwatch\nprint('alive')"],
        env=env, capture_output=True, text=True, timeout=60)
    program = subprocess.run([sys.executable, "-c", "import damperwatch\nprint('alive')"],
                             env=env, capture_output=True, text=True, timeout=60)
    assert worker.returncode == 1 and worker.stdout == ""
    assert program.returncode == 0 and program.stdout == "alive\n"
