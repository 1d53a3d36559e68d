"""Dataset generation: the issue-11 run, old path against new, codecs, time shares, memory.

The run (issue 11), exactly::

    damperwatch generate -o d.h5 --speeds 60 80 100 120 140 160 --realisations 3 \\
        --length 2000 --fs 500 --no-progress --jobs J

450 records of 2 km at 500 Hz (22 501 to 60 001 samples x 5 channels), default
compression, writing included.  Parts (``--part``, default all):

``run``     The command above for ``--jobs 1`` and ``--jobs 2``, with the code of
            this tree ("new"), of a baseline revision ("old", ``git archive``
            of ``--baseline``, default the commit before the performance work)
            and of an intermediate one ("prev", ``--previous``, default the
            state before the last round of work), one after the other in this
            run.  For each: wall time of the whole command, the generation time
            it prints, CPU seconds of the process tree (``wait4`` rusage: user +
            system, workers included), the load average before and after, and
            the file size per record.
``codecs``  Each compression on the same 30 records of the run: CPU ms per record
            to encode (median) and kB per record stored.
``shares``  An in-process (``n_jobs=1``) generation of the 450 records with each
            code: the share of time spent simulating, compressing and writing
            (everything else in the parent: writing, commits, labels).
``memory``  Peak RSS of the process tree for 150, 600 and 1200 records of the same
            grid (``--jobs 2``): flat memory means the same peak.
``instructions``  Instructions per record (valgrind's callgrind; not run by default,
            about 3 minutes per code): 30 records of the run simulated and encoded
            in one process once and three times, the difference over 60 records;
            the one figure the load of a shared machine does not move.
``ceiling``   Two ``--jobs 1`` commands at once against one alone: what two
            independent processes give on this machine, the most ``--jobs 2`` can
            reach over ``--jobs 1`` (not run by default).
``timeline``  One run of the command (this code) with timestamps, ``--jobs 2`` then
            ``--jobs 1`` (``--repeat`` times): the serial start before the first
            worker batch, how busy the workers are and how much of that is CPU,
            the parent's CPU and commits, the tail after the last batch (not run
            by default).

The machine is shared: wall-clock rates depend on the load, so every figure
comes with the load average, and the quiet-machine rate is *estimated* from CPU
time: ``records / CPU s`` for one worker, ``2 x records / CPU s`` for two on
two cores (an upper bound: it assumes both cores busy all the time).

Every code runs from compiled bytecode, as an installed package does (written to
a temporary ``PYTHONPYCACHEPREFIX`` by an untimed warm-up); ``--no-bytecode``
compiles the modules at every start instead (``PYTHONDONTWRITEBYTECODE=1`` with a
source tree, about 65 ms of CPU per command).

Usage: ``python benchmarks/bench_generate.py [--part run codecs shares memory instructions]
[--baseline REV] [--previous REV] [--repeat N] [--no-bytecode] [--json FILE]``.
Each part takes well under 3 minutes on a quiet 2-core machine; under heavy load
run the parts one at a time.

Measured 2026-12-16, 11:02 UTC (``--part run --repeat 3 --previous 0fcc070``, load
2.6-5.0 from other jobs; fastest of 3 repeats, 450 records each): whole command
``--jobs 1`` / ``--jobs 2``: new 91 / 178 records/s (generation time 100 / 205; est.
from CPU 122 / 274), 0fcc070 92 / 129, old (eb6e720) 34 / 30; ratio 1.97 for new, but
its ``--jobs 1`` repeat was slowed by the other jobs (more CPU than ``--jobs 2``).
Three runs at load 3.5-6.2 the same morning: new 86-115 / 115-159 records/s, ratio
1.34-1.40.  ``--part memory``: 258, 276, 284 MB for 150, 600, 1200 records.  The
targets (200 records/s, 1.8x) need a quiet machine to be shown; see
``docs/datasets.md``.

Measured 2026-12-16, 14:11 UTC (``--part run --repeat 3 --previous 4c302f8``, load 2.6-4.0,
450 records each, range of 3 repeats): whole command ``--jobs 1`` / ``--jobs 2``: new
87-120 / 92-148 records/s, 4c302f8 87-99 / 133-144, old 37-42 / 32-57; ``--part
instructions``: 34.1 against 38.5 million instructions per record (4c302f8).

Measured 2026-12-16, 16:15 UTC (``--part run timeline --repeat 3 --previous fed57b4``,
load 4.2-4.9 from other jobs, 450 records each, range of 3 repeats): whole command
``--jobs 1`` / ``--jobs 2``: new 92-147 / 114-187 records/s, fed57b4 95-126 / 151-194,
old 37-47 / 30-34; timeline of ``--jobs 2``: serial start 0.28-0.33 s, workers busy
97-99 % but on the CPU 51-61 % of that. ``--part instructions``: 34.05 million
instructions per record, start-up to the fork 775 million (23 records), warm-up of a
process 302 million (8.9 records).

Measured 2026-12-16, 20:46-20:52 UTC (the helper's job paused, load 1.3-1.5 from its
queue; ``--part run --repeat 2 --previous 79a25be``, then ``--part ceiling timeline
--repeat 3``), after Blosc2 went to one thread (``BLOSC_NTHREADS=1`` unless set;
79a25be is the commit before): whole command ``--jobs 1`` / ``--jobs 2``: new 211 /
344 records/s (ratio 1.63; generation time 1.67), 79a25be 200-206 / 287-289 (1.41),
old (eb6e720) 56-57 / 75.  Ceiling: one ``--jobs 1`` command alone 2.29 s, two at once
2.32 s, so two processes give 1.97x one on this machine.  Timeline: ``--jobs 2`` 1.39-1.48
s, serial start 0.19-0.22 s (``--jobs 1``: 0.15-0.17 s), workers on the CPU 86-97 % of
their busy time, parent 0.51-0.53 s of CPU.  ``perf stat``: 2.37 s of CPU for ``--jobs 1``,
2.47 s for ``--jobs 2`` (1.77 CPUs used over 1.40 s).  The 1.8x target needs the
``--jobs 2`` run 0.07 s shorter: about its serial start (imports 0.13 s, the encoder's
check 0.04 s, the fork) plus the parent's writing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The user's Blosc2 thread count, if any: each code sets its own default (or none).
_USER_BLOSC_NTHREADS = os.environ.get("BLOSC_NTHREADS")
#: The commit before the performance work of issue 11 (gzip chunks, loky workers).
BASELINE = "eb6e720"
#: The state after the first round of that work (chirp-z closed form, Blosc2 through an
#: in-memory HDF5 dataset, forked workers with shared memory).
PREVIOUS = "57cd691"
SPEEDS = ("60", "80", "100", "120", "140", "160")
ARGS = ["generate", "-o", "d.h5", "--speeds", *SPEEDS, "--realisations", "3", "--length",
        "2000", "--fs", "500", "--no-progress"]
N_RECORDS = 450
#: What the ``damperwatch`` console script runs: ``console_main`` where the code has one
#: (it ends ``generate`` without the interpreter's teardown), ``main`` before.
_MAIN = ("import sys; import damperwatch.cli as c; "
         "sys.exit(getattr(c, 'console_main', c.main)(sys.argv[1:]))")

_SPEC = ("DatasetSpec(speeds=(60.0, 80.0, 100.0, 120.0, 140.0, 160.0), realisations={r}, "
         "length=2000.0, fs=500.0, healthy_repeats=5)")

_SHARES_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from damperwatch.datasets import DatasetSpec
from damperwatch.datasets.generate import fill
from damperwatch.datasets.writer import DatasetWriter
spec = SPEC
t1 = time.perf_counter()
cpu0 = time.process_time()
writer = DatasetWriter.create(sys.argv[1], spec)
totals = fill(writer, n_jobs=1, progress=False)
writer.finish()
writer.close()
print(json.dumps({"wall": time.perf_counter() - t1, "cpu": time.process_time() - cpu0,
                  "import": t1 - t0, "simulate": totals["simulate"],
                  "encode": totals["encode"], "records": spec.n_records,
                  "compression": writer.compression}))
"""

_INSTRUCTIONS_CHILD = """
import importlib, sys
G = importlib.import_module("damperwatch.datasets.generate")
from damperwatch.datasets import DatasetSpec
G.keep_large_arrays_mapped()
spec = SPEC
compression = "blosc2-lz4"
if hasattr(G, "check_feasible"):
    G.check_feasible(spec)
if hasattr(G, "_prepare_fork"):
    G._prepare_fork(spec, compression)
indices = list(range(0, spec.n_records, 15))
for _ in range(int(sys.argv[1])):
    G._compute_batch(spec, indices, compression)
"""

#: The console script's run of the issue's command with timestamps (``time.time()``
#: less the start the bench passes in), per process into ``LOG_DIR/<pid>.txt``: the
#: parent's phases and every worker batch's start, wall and CPU seconds.
_TIMELINE_CHILD = """
import os, resource, sys, time
T0, LOG = float(sys.argv[1]), sys.argv[2]
def mark(what):
    with open(os.path.join(LOG, f"{os.getpid()}.txt"), "a") as fh:
        fh.write(f"{time.time() - T0:.4f} {what}\\n")
mark("start")
import damperwatch.cli as cli
import damperwatch.datasets.generate
import damperwatch.datasets.writer as W
G = sys.modules["damperwatch.datasets.generate"]
mark("imported")
batch = G._compute_batch
def timed_batch(spec, indices, compression, slots=None):
    t, c = time.time(), time.process_time()
    out = batch(spec, indices, compression, slots)
    mark(f"batch {len(indices)} {t - T0:.4f} {time.time() - t:.4f} {time.process_time() - c:.4f}")
    return out
G._compute_batch = timed_batch
def wrap(owner, name, label):
    inner = getattr(owner, name)
    def outer(*args, **kwargs):
        mark(label + " start")
        try:
            return inner(*args, **kwargs)
        finally:
            mark(label + " end")
    setattr(owner, name, outer)
wrap(G._ForkedPool, "__init__", "pool")
wrap(W.DatasetWriter, "commit", "commit")
wrap(W.DatasetWriter, "finish", "finish")
exit_ = os._exit
def quick_exit(code):
    usage = resource.getrusage(resource.RUSAGE_SELF)
    mark(f"cpu {usage.ru_utime + usage.ru_stime:.4f}")
    exit_(code)
os._exit = quick_exit  # the console script's end, and a forked worker's
cli.console_main(sys.argv[3:])
"""

_MEMORY_CHILD = """
import sys
from damperwatch.datasets import DatasetSpec, generate
spec = SPEC
generate(spec, sys.argv[1], n_jobs=2, overwrite=True, progress=False)
"""


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def baseline_tree(rev: str, tmp: Path) -> Path:
    """The ``damperwatch`` package of revision ``rev``, extracted under ``tmp``."""
    out = tmp / f"baseline-{rev}"
    out.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "damperwatch"],
                             check=True, capture_output=True).stdout
    archive_path = tmp / f"baseline-{rev}.tar"
    archive_path.write_bytes(archive)
    with tarfile.open(archive_path) as tar:
        if hasattr(tarfile, "data_filter"):
            tar.extractall(out, filter="data")
        else:
            tar.extractall(out)  # our own repository's archive
    return out


#: Folder of the compiled bytecode of every code's modules (None: compile on every start).
_PYCACHE: Path | None = None


def _env(code: Path) -> dict:
    """The child's environment: the package at ``code``, as a user runs it.

    An installed package runs from its compiled bytecode (pip compiles it at
    install time).  Here the trees are plain source, and this machine sets
    ``PYTHONDONTWRITEBYTECODE=1``, so by default the bytecode goes to a
    ``PYTHONPYCACHEPREFIX`` folder, written by an untimed warm-up
    (:func:`compile_tree`); ``--no-bytecode`` compiles every module at every
    start (about 65 ms of CPU per command for damperwatch's own modules).
    No thread settings of our own.
    """
    env = dict(os.environ, PYTHONPATH=str(code))
    if _USER_BLOSC_NTHREADS is None:  # set by damperwatch's import here, not by the user
        env.pop("BLOSC_NTHREADS", None)
    if _PYCACHE is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(_PYCACHE)
    return env


def compile_tree(code: Path) -> None:
    """Write the bytecode of the package at ``code`` (and of the imports a start needs)."""
    if _PYCACHE is None:
        return
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(code / "damperwatch")],
                   env=_env(code), check=True, stdout=subprocess.DEVNULL)
    subprocess.run([sys.executable, "-c", "import damperwatch.cli as c; c.build_parser()"],
                   env=_env(code), check=True, cwd=code)


def exact_run(code: Path, jobs: int, tmp: Path) -> dict:
    """The issue's command with the package at ``code``, in a child process."""
    out = tmp / "d.h5"
    out.unlink(missing_ok=True)
    load0 = _load()
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", _MAIN, *ARGS, "--jobs", str(jobs)],
                            cwd=tmp, env=_env(code), stdout=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    text = proc.stdout.read()
    proc.stdout.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"generate failed:\n{text}")
    generation = float(text.rsplit(" in ", 1)[1].split(" s", 1)[0])
    cpu = usage.ru_utime + usage.ru_stime
    return {"jobs": jobs, "wall": wall, "generation": generation, "cpu": cpu,
            "load_before": load0, "load_after": _load(),
            "bytes_per_record": out.stat().st_size / N_RECORDS,
            "rate_wall": N_RECORDS / wall, "rate_generation": N_RECORDS / generation,
            "cpu_ms_per_record": 1e3 * cpu / N_RECORDS,
            "rate_estimate": min(jobs, os.cpu_count() or 1) * N_RECORDS / cpu}


def part_run(codes: dict[str, Path], tmp: Path, repeat: int = 1) -> list[dict]:
    """The issue's command for each code and ``--jobs 1, 2``, interleaved, ``repeat`` times."""
    print(f"\nthe issue-11 run: {' '.join(ARGS)} --jobs J ({N_RECORDS} records)")
    print(f"{'code':<5}{'jobs':>5}{'wall s':>8}{'rec/s':>7}{'gen s':>7}{'rec/s':>7}"
          f"{'CPU s':>7}{'ms/rec':>8}{'est. rec/s':>11}{'kB/rec':>8}  load")
    rows = []
    for _ in range(repeat):
        for name, code in codes.items():
            for jobs in (1, 2):
                rows.append(_print_run(exact_run(code, jobs, tmp), name))
    print("wall: whole command (start-up included); gen: the time generate prints; CPU: "
          "process tree, user + system; est.: quiet-machine rate estimated from CPU time "
          "(jobs x records / CPU s), an estimate, not a measurement")
    best = {(r["code"], r["jobs"]): r for r in sorted(rows, key=lambda r: -r["wall"])}
    if repeat > 1:
        print(f"ratios below use the fastest (whole command) of the {repeat} repeats of each")
    for name in codes:
        one, two = best[(name, 1)], best[(name, 2)]
        print(f"{name}: --jobs 2 / --jobs 1 = {two['rate_generation'] / one['rate_generation']:.2f}"
              f" (generation time), {two['rate_wall'] / one['rate_wall']:.2f} (whole command),"
              f" {two['rate_estimate'] / one['rate_estimate']:.2f} (CPU-time estimate)")
    for other in [c for c in codes if c != "new"]:
        for j in (1, 2):
            new, old = best[("new", j)], best[(other, j)]
            print(f"new / {other}, --jobs {j}: CPU per record {old['cpu'] / new['cpu']:.2f}x "
                  f"less, whole command {old['wall'] / new['wall']:.2f}x shorter, generation "
                  f"time {old['generation'] / new['generation']:.2f}x shorter")
    new2 = best[("new", 2)]
    print(f"target (issue 11): >= 200 records/s on 2 cores, whole command: "
          f"{new2['rate_wall']:.0f} (generation time alone: {new2['rate_generation']:.0f}); "
          f"--jobs 2 >= 1.8x --jobs 1: {new2['rate_wall'] / best[('new', 1)]['rate_wall']:.2f} "
          f"(whole command), {new2['rate_generation'] / best[('new', 1)]['rate_generation']:.2f}"
          " (generation time)")
    return rows


def part_ceiling(tmp: Path, repeat: int = 1) -> dict:
    """What two processes can give on this machine: two ``--jobs 1`` commands at once.

    The same command (this code) alone, then two copies started together in
    separate folders, ``repeat`` times each.  Two independent processes share
    nothing of ours (no pool, no parent, no file), so ``2 x alone / together`` is
    the most any ``--jobs 2`` could reach over ``--jobs 1`` here, before its own
    serial start and its parent's writing.
    """
    alone, together = [], []
    dirs = [tmp / "ceiling-a", tmp / "ceiling-b"]
    for d in dirs:
        d.mkdir(exist_ok=True)
    cmd = [sys.executable, "-c", _MAIN, *ARGS, "--jobs", "1"]
    for _ in range(repeat):
        alone.append(exact_run(ROOT, 1, dirs[0])["wall"])
        for d in dirs:
            (d / "d.h5").unlink(missing_ok=True)
        t0 = time.perf_counter()
        procs = [subprocess.Popen(cmd, cwd=d, env=_env(ROOT), stdout=subprocess.DEVNULL)
                 for d in dirs]
        ends = []
        for proc in procs:
            if proc.wait() != 0:
                raise RuntimeError("a ceiling run failed")
            ends.append(time.perf_counter() - t0)
        together.append(max(ends))
    best_alone, best_together = min(alone), min(together)
    ratio = 2 * best_alone / best_together
    print(f"\nceiling: one --jobs 1 command alone {best_alone:.2f} s, two at once "
          f"{best_together:.2f} s (fastest of {repeat}): two processes give {ratio:.2f}x "
          "one here (the most --jobs 2 could reach over --jobs 1)")
    return {"alone_s": alone, "together_s": together, "ratio": ratio}


def _print_run(r: dict, name: str) -> dict:
    r["code"] = name
    print(f"{name:<5}{r['jobs']:>5}{r['wall']:>8.2f}{r['rate_wall']:>7.0f}"
          f"{r['generation']:>7.2f}{r['rate_generation']:>7.0f}{r['cpu']:>7.2f}"
          f"{r['cpu_ms_per_record']:>8.1f}{r['rate_estimate']:>11.0f}"
          f"{r['bytes_per_record'] / 1e3:>8.0f}  {r['load_before']:.1f} -> "
          f"{r['load_after']:.1f}")
    return r


def part_codecs(tmp: Path) -> list[dict]:
    import numpy as np

    from damperwatch.datasets import DatasetSpec, record_for
    from damperwatch.datasets.schema import CODECS, encode_chunk

    spec = DatasetSpec(speeds=tuple(float(v) for v in SPEEDS), realisations=3,
                       length=2000.0, fs=500.0, healthy_repeats=5)
    records = [record_for(spec, i).accelerations for i in range(0, N_RECORDS, 15)]
    raw = 4 * len(spec.channels) * spec.max_samples
    print(f"\ncodecs, on {len(records)} records of the run (raw chunk {raw / 1e3:.0f} kB, "
          f"load {_load():.1f}):")
    print(f"{'compression':<13}{'encode ms':>10}{'kB/rec':>8}{'of raw':>8}  what")
    rows = []
    for name, (_, what) in CODECS.items():
        encode_chunk(records[0], spec.max_samples, name)  # warm (in-memory HDF5 file)
        times, sizes = [], []
        for acc in records:
            t0 = time.process_time()
            chunk = encode_chunk(acc, spec.max_samples, name)
            times.append(time.process_time() - t0)
            sizes.append(len(chunk))
        r = {"compression": name, "encode_ms": 1e3 * float(np.median(times)),
             "bytes_per_record": float(np.mean(sizes)), "of_raw": float(np.mean(sizes)) / raw}
        rows.append(r)
        print(f"{name:<13}{r['encode_ms']:>10.2f}{r['bytes_per_record'] / 1e3:>8.0f}"
              f"{r['of_raw']:>8.0%}  {what}")
    return rows


def part_shares(codes: dict[str, Path], tmp: Path) -> list[dict]:
    print(f"\nwhere the time goes: in-process generation (n_jobs=1) of the {N_RECORDS} records, "
          "default compression of each code")
    print(f"{'code':<5}{'codec':>12}{'wall s':>8}{'CPU s':>7}{'simulate':>10}{'compress':>10}"
          f"{'write+rest':>11}  load")
    rows = []
    script = _SHARES_CHILD.replace("SPEC", _SPEC.format(r=3))
    for name, code in codes.items():
        load0 = _load()
        # cwd=tmp: with ``-c`` the working directory comes first on sys.path.
        out = subprocess.run([sys.executable, "-c", script, str(tmp / f"shares-{name}.h5")],
                             env=_env(code), cwd=tmp, capture_output=True, text=True,
                             check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        r.update(code=name, load_before=load0, load_after=_load())
        rest = r["wall"] - r["simulate"] - r["encode"]
        rows.append(r)
        print(f"{name:<5}{r['compression']:>12}{r['wall']:>8.2f}{r['cpu']:>7.2f}"
              f"{r['simulate'] / r['wall']:>10.0%}{r['encode'] / r['wall']:>10.0%}"
              f"{rest / r['wall']:>11.0%}  {r['load_before']:.1f} -> {r['load_after']:.1f}")
    print("shares of the wall time of the generation (imports excluded); compress = encoding "
          "the chunk in the worker, write+rest = the parent's writes, commits and labels")
    return rows


def _callgrind_total(code: Path, tmp: Path, passes: int) -> int:
    """Instructions (callgrind ``Ir``) of the instructions child with ``passes`` passes."""
    script = _INSTRUCTIONS_CHILD.replace("SPEC", _SPEC.format(r=3))
    out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                          sys.executable, "-c", script, str(passes)],
                         env=dict(_env(code), OPENBLAS_NUM_THREADS="1"), cwd=tmp,
                         capture_output=True, text=True, check=True)
    return int(out.stderr.rsplit("Collected : ", 1)[1].split()[0])


def part_instructions(codes: dict[str, Path], tmp: Path) -> list[dict]:
    """Instructions per record (callgrind), warm, in one process: independent of the load.

    30 records of the run (every 15th: all speeds and damper states) simulated
    and encoded (``_compute_batch``, default compression) once, then three
    times; the difference over 60 records is the warm cost of a record, start-up,
    model builds and plans excluded.  A run with no pass gives the start-up to
    where ``generate`` forks (imports, spec, feasibility check, encoder); the
    one-pass run less that and 30 warm records is the warm-up of a process
    (models, chirp-z plans, scan tables: what every forked worker builds for
    itself).  Needs ``valgrind``; about 4 minutes per code.
    """
    import shutil

    print("\ninstructions per record (valgrind callgrind, warm, 30 records x 2 passes, "
          "simulate + encode, one process; the same whatever the load):")
    if shutil.which("valgrind") is None:
        print("  valgrind not found: skipped")
        return []
    rows = []
    for name, code in codes.items():
        # Untimed, without valgrind: the bytecode of every module the child imports is
        # written first (else the first measured run compiles it, and the difference
        # of the two runs loses that).
        subprocess.run([sys.executable, "-c", _INSTRUCTIONS_CHILD.replace(
            "SPEC", _SPEC.format(r=3)), "0"], env=_env(code), cwd=tmp, check=True)
        zero, one, three = (_callgrind_total(code, tmp, p) for p in (0, 1, 3))
        per_record = (three - one) / 60
        r = {"code": name, "instructions_per_record": per_record,
             "one_pass_total": one, "start_total": zero,
             "warm_up": one - zero - 30 * per_record}
        rows.append(r)
        print(f"  {name:<5}{per_record / 1e6:8.2f} million per record "
              f"(whole one-pass process {one / 1e6:.0f} million; start-up to the fork "
              f"{zero / 1e6:.0f} million = {zero / per_record:.0f} records; warm-up of a "
              f"process, first pass less a warm one, {r['warm_up'] / 1e6:.0f} million = "
              f"{r['warm_up'] / per_record:.1f} records)")
    return rows


def part_timeline(tmp: Path, jobs: int = 2) -> dict:
    """Where the wall time of one ``--jobs J`` run of the issue's command goes.

    The console script runs with timestamps (:data:`_TIMELINE_CHILD`): the
    serial start (interpreter, imports, checks, fork) until the first worker
    batch starts, how busy the workers are from then on (the sum of their
    batches' wall time over the span: below 100 % when they wait for the
    parent to free a slot, or for a task), their CPU against that wall time
    (below it when another process has the core), the parent's CPU, the
    commits, and the tail after the last batch.
    """
    log = tmp / "timeline"
    log.mkdir(exist_ok=True)
    for f in log.iterdir():
        f.unlink()
    (tmp / "d.h5").unlink(missing_ok=True)
    load0 = _load()
    t0 = time.time()
    subprocess.run([sys.executable, "-c", _TIMELINE_CHILD, repr(t0), str(log), *ARGS,
                    "--jobs", str(jobs)], cwd=tmp, env=_env(ROOT), check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.time() - t0
    events = {}
    for f in log.iterdir():
        events[int(f.stem)] = [line.split() for line in f.read_text().splitlines()]
    parent = min(events, key=lambda pid: float(events[pid][0][0]))
    workers = {pid: [e for e in ev if e[1] == "batch"] for pid, ev in events.items()
               if pid != parent and any(e[1] == "batch" for e in ev)}
    if jobs == 1:
        workers = {parent: [e for e in events[parent] if e[1] == "batch"]}
    first = min(float(b[3]) for bs in workers.values() for b in bs)
    last = max(float(b[3]) + float(b[4]) for bs in workers.values() for b in bs)
    ev = {e[1] + ("" if len(e) < 3 else " " + e[2]): float(e[0]) for e in events[parent]
          if e[1] != "batch"}
    commits = [float(b[0]) - float(a[0]) for a, b in zip(events[parent], events[parent][1:])
               if a[1] == "commit" and a[2] == "start" and b[1] == "commit"]
    cpu_parent = next(float(e[2]) for e in reversed(events[parent]) if e[1] == "cpu")
    print(f"\ntimeline of one --jobs {jobs} run ({N_RECORDS} records; load {load0:.1f} -> "
          f"{_load():.1f}): whole {wall:.2f} s")
    print(f"  interpreter + imports {ev['imported']:.3f} s; first batch starts at "
          f"{first:.3f} s (serial start); last batch ends at {last:.3f} s; tail "
          f"{wall - last:.3f} s")
    rows = {}
    for pid, bs in workers.items():
        busy = sum(float(b[4]) for b in bs)
        cpu = sum(float(b[5]) for b in bs)
        rows[pid] = {"batches": len(bs), "busy": busy, "cpu": cpu}
        print(f"  worker {pid}: {len(bs)} batches, busy {busy:.2f} s of {last - first:.2f} s "
              f"({busy / (last - first):.0%}), CPU {cpu:.2f} s ({cpu / busy:.0%} of its busy "
              f"wall)")
    print(f"  parent CPU {cpu_parent:.2f} s (start-up, writing, commits); commits "
          f"{', '.join(f'{1e3 * c:.0f}' for c in commits)} ms")
    return {"jobs": jobs, "wall": wall, "serial_start": first, "last_batch_end": last,
            "tail": wall - last, "workers": list(rows.values()), "parent_cpu": cpu_parent,
            "commits": commits, "load_before": load0}


def _tree_rss(root: int) -> int:
    """RSS of ``root`` and all its descendants [bytes]."""
    def rss(pid: int) -> int:
        try:
            with open(f"/proc/{pid}/status") as fh:
                for line in fh:
                    if line.startswith("VmRSS:"):
                        return int(line.split()[1]) * 1024
        except OSError:
            return 0
        return 0

    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    total, stack = 0, [root]
    while stack:
        pid = stack.pop()
        total += rss(pid)
        stack.extend(children.get(pid, []))
    return total


def part_memory(tmp: Path) -> list[dict]:
    print("\npeak memory, --jobs 2, default compression (process tree RSS, sampled every 20 ms):")
    rows = []
    for realisations in (1, 4, 8):
        script = _MEMORY_CHILD.replace("SPEC", _SPEC.format(r=realisations))
        proc = subprocess.Popen([sys.executable, "-c", script, str(tmp / "mem.h5")],
                                env=_env(ROOT), cwd=tmp)
        peak = 0
        while proc.poll() is None:
            peak = max(peak, _tree_rss(proc.pid))
            time.sleep(0.02)
        if proc.returncode != 0:
            raise RuntimeError("memory child failed")
        r = {"records": 150 * realisations, "tree_mb": peak / 1e6}
        rows.append(r)
        print(f"  {r['records']:>5} records: {r['tree_mb']:6.0f} MB")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", nargs="+", default=["run", "codecs", "shares", "memory"],
                        choices=["run", "codecs", "shares", "memory", "instructions",
                                 "timeline", "ceiling"])
    parser.add_argument("--baseline", default=BASELINE,
                        help=f"git revision of the old path (default {BASELINE}); 'none' to skip")
    parser.add_argument("--previous", default=PREVIOUS,
                        help=f"git revision of an intermediate state (default {PREVIOUS}); "
                             "'none' to skip")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    parser.add_argument("--repeat", type=int, default=1,
                        help="run the issue-11 commands this many times, interleaved (ratios "
                             "from the fastest run of each)")
    parser.add_argument("--no-bytecode", action="store_true",
                        help="compile the modules at every start (as with "
                             "PYTHONDONTWRITEBYTECODE=1 and a source tree) instead of running "
                             "from bytecode as an installed package does")
    args = parser.parse_args(argv)
    global _PYCACHE
    print(f"damperwatch dataset generation (issue 11); {os.cpu_count()} CPU(s), load average "
          f"{_load():.1f} at the start; modules "
          f"{'compiled at every start' if args.no_bytecode else 'from bytecode (as installed)'}")
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        _PYCACHE = None if args.no_bytecode else tmp / "pycache"
        codes = {"new": ROOT}
        for name, rev in (("prev", args.previous), ("old", args.baseline)):
            if rev != "none" and {"run", "shares", "instructions"} & set(args.part):
                codes[name] = baseline_tree(rev, tmp)
        for code in codes.values():
            compile_tree(code)
        if "run" in args.part:
            results["run"] = part_run(codes, tmp, args.repeat)
        if "codecs" in args.part:
            results["codecs"] = part_codecs(tmp)
        if "shares" in args.part:
            results["shares"] = part_shares(codes, tmp)
        if "memory" in args.part:
            results["memory"] = part_memory(tmp)
        if "instructions" in args.part:
            results["instructions"] = part_instructions(codes, tmp)
        if "ceiling" in args.part:
            results["ceiling"] = part_ceiling(tmp, args.repeat)
        if "timeline" in args.part:
            results["timeline"] = [part_timeline(tmp, jobs) for jobs in (2, 1)
                                   for _ in range(args.repeat)]
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
