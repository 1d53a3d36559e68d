"""Records per second of ``damperwatch evaluate`` and ``damperwatch score``, per detector.

A dataset of 75 records of 2 km at 140 km/h, 500 Hz (issue 11's record length)
is generated once (and, for the classifier, a 100-record training set and a
model, ``damperwatch train``); then, with the console script's entry point in a
child process:

``evaluate``  ``--detector D --max-records N --jobs J`` for N = 10 and 60 and J = 1, 2:
              wall time and CPU seconds of the process tree (user + system,
              workers included).  The per-record cost is the slope between the
              two sizes, so start-up (imports, model builds, figures) drops out.
``score``     ``--speed 140 --detector D --jobs J`` on 5 and 30 CSV files exported
              from the dataset (``dataset export``), J = 1, 2; same slope.

Detectors: ``rms``, ``kalman`` and ``classifier`` (default all three).  Records/s
of the whole command are ``N / wall``; the slope's ``1 / (s per record)`` is the
rate a long run approaches.  ``--jobs 2`` runs in workers forked from the command
(this code, on Linux), which it waits for: ``wait4`` counts their CPU.  Codes before
that used joblib's loky workers, which outlive the command: ``wait4`` does not see all
of their CPU, so only the wall figures of their ``--jobs 2`` rows are measurements.

The machine is shared: every figure carries the load average.  With ``--baseline
REV`` every command also runs with the package of git revision REV (``git archive``,
on ``PYTHONPATH``), interleaved with this tree's, so the two are compared in one run.

Usage: ``python benchmarks/bench_scoring.py [--detector rms kalman classifier]
[--part evaluate score] [--baseline REV] [--repeat N] [--json FILE]``.  Every command runs from
compiled bytecode, as an installed package does (written by an untimed warm-up run).

Measured 2026-12-16, 10:38 UTC (``--detector rms --part evaluate --baseline 0fcc070``,
load 5.0-6.1, 60 records): ``evaluate --detector rms --jobs 1`` CPU slope 14 ms per
record against 19 for 0fcc070 (which scored every record twice), 9.1 against 7.6
records/s whole command.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: What the ``damperwatch`` console script runs (``console_main`` where the code has one).
_MAIN = ("import sys; import damperwatch.cli as c; "
         "sys.exit(getattr(c, 'console_main', c.main)(sys.argv[1:]))")


def _load() -> float:
    return os.getloadavg()[0]


ROOT = Path(__file__).resolve().parents[1]


def baseline_tree(rev: str, tmp: Path) -> Path:
    """The ``damperwatch`` package of revision ``rev``, extracted under ``tmp``."""
    import tarfile

    out = tmp / f"baseline-{rev}"
    out.mkdir()
    archive = tmp / f"baseline-{rev}.tar"
    archive.write_bytes(subprocess.run(["git", "-C", str(ROOT), "archive", rev, "damperwatch"],
                                       check=True, capture_output=True).stdout)
    with tarfile.open(archive) as tar:
        tar.extractall(out, **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    return out


#: Folder of the compiled bytecode of every code's modules (set in main): the commands
#: run from bytecode, as an installed package does, not compiling every module at start.
_PYCACHE: Path | None = None


def best(args: list[str], cwd: Path, code: Path | None, repeat: int) -> tuple[float, float]:
    """The fastest of ``repeat`` runs of ``damperwatch ARGS``: (least wall s, least CPU s)."""
    runs = [cli(args, cwd, code) for _ in range(repeat)]
    return min(r[0] for r in runs), min(r[1] for r in runs)


def cli(args: list[str], cwd: Path, code: Path | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the process tree) of ``damperwatch ARGS`` (package at ``code``)."""
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code)
    if _PYCACHE is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(_PYCACHE)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", _MAIN, *args], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(proc.pid, 0)
    err = proc.stderr.read()
    proc.stderr.close()
    if os.waitstatus_to_exitcode(status) not in (0, 1):  # evaluate exits 1 on missed targets
        raise RuntimeError(f"damperwatch {' '.join(args)} failed:\n{err}")
    return time.perf_counter() - t0, usage.ru_utime + usage.ru_stime


def _row(label: str, small: int, large: int, a: tuple, b: tuple, jobs: int, load: float) -> dict:
    wall_slope = (b[0] - a[0]) / (large - small)
    cpu_slope = (b[1] - a[1]) / (large - small)
    r = {"what": label, "jobs": jobs, "records": large, "wall": b[0], "cpu": b[1],
         "rate_wall": large / b[0], "per_record_wall": wall_slope,
         "rate_slope": 1.0 / wall_slope if wall_slope > 0 else float("inf"),
         "per_record_cpu": cpu_slope, "load": load}
    print(f"{label:<34}{jobs:>5}{large:>8}{b[0]:>8.1f}{r['rate_wall']:>8.1f}"
          f"{1e3 * wall_slope:>10.0f}{r['rate_slope']:>9.1f}{1e3 * cpu_slope:>10.0f}"
          f"{load:>7.1f}")
    return r


HEADER = (f"{'command, detector':<34}{'jobs':>5}{'records':>8}{'wall s':>8}{'rec/s':>8}"
          f"{'ms/rec':>10}{'slope/s':>9}{'CPU ms':>10}{'load':>7}")


def _ratios(rows: list[dict]) -> None:
    """--jobs 2 against --jobs 1 of the same command, detector and code (wall, one run)."""
    one = {r["what"]: r for r in rows if r["jobs"] == 1}
    for r in rows:
        if r["jobs"] == 2 and r["what"] in one:
            o = one[r["what"]]
            print(f"  {r['what']}: --jobs 2 / --jobs 1 = {r['rate_wall'] / o['rate_wall']:.2f} "
                  f"(whole command, {r['records']} records), "
                  f"{o['per_record_wall'] / r['per_record_wall']:.2f} (slope)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--detector", nargs="+", default=["rms", "kalman", "classifier"],
                        choices=["rms", "kalman", "classifier"])
    parser.add_argument("--part", nargs="+", default=["evaluate", "score"],
                        choices=["evaluate", "score"])
    parser.add_argument("--baseline", metavar="REV",
                        help="also run every command with the package of this git revision")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    parser.add_argument("--repeat", type=int, default=1,
                        help="run every command this many times, take the fastest (wall and "
                             "CPU separately)")
    args = parser.parse_args(argv)
    print(f"evaluate / score throughput; {os.cpu_count()} CPU(s), load {_load():.1f}")
    rows: list[dict] = []
    global _PYCACHE
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        _PYCACHE = tmp / "pycache"
        codes = {"new": ROOT}
        if args.baseline:
            codes[args.baseline] = baseline_tree(args.baseline, tmp)
        cli(["generate", "-o", "ds.h5", "--speeds", "140", "--realisations", "3",
             "--length", "2000", "--no-progress", "--seed", "3"], tmp)  # 75 records
        model = {}
        if "classifier" in args.detector:
            cli(["generate", "-o", "train.h5", "--speeds", "140", "--realisations", "4",
                 "--length", "2000", "--no-progress", "--seed", "4"], tmp)  # 100 records
            cli(["train", "train.h5", "-o", "clf.skops"], tmp)
            model = {"classifier": ["--model", "clf.skops"]}
        # Untimed: every code's bytecode is written and the files are in the page cache.
        for name, code in codes.items():
            for det in args.detector:
                cli(["evaluate", "ds.h5", "--detector", det, *model.get(det, []),
                     "--max-records", "2", "-o", f"warm-{name}-{det}"], tmp, code)
        print(HEADER)
        print("(rec/s: records / wall of the whole command; ms/rec: wall slope between the two "
              "sizes, start-up excluded, slope/s its inverse; CPU ms: CPU slope of what wait4 "
              "counts -- all of it for forked workers, not all of loky's)")
        if "evaluate" in args.part:
            for det in args.detector:
                for jobs in (1, 2):
                    for name, code in codes.items():
                        runs = [best(["evaluate", "ds.h5", "--detector", det,
                                      *model.get(det, []), "--max-records", str(n), "--jobs",
                                      str(jobs), "-o", f"ev-{name}-{det}-{jobs}-{n}",
                                      "--overwrite"], tmp, code, args.repeat)
                                for n in (10, 60)]
                        rows.append(_row(f"evaluate {det}" + (f" ({name})" if args.baseline
                                                               else ""),
                                         10, 60, *runs, jobs, _load()))
        if "score" in args.part:
            files = []
            for i in range(30):
                name = f"rec{i}.csv"
                cli(["dataset", "export", "ds.h5", "--index", str(i), "-o", name], tmp)
                files.append(name)
            for det in args.detector:
                for jobs in (1, 2):
                    for name, code in codes.items():
                        runs = [best(["score", "--speed", "140", "--detector", det,
                                      *model.get(det, []), "--json", "--jobs", str(jobs),
                                      *files[:n]], tmp, code, args.repeat)
                                for n in (5, 30)]
                        rows.append(_row(f"score {det}" + (f" ({name})" if args.baseline
                                                            else ""),
                                         5, 30, *runs, jobs, _load()))
    print("ratios, one run:")
    _ratios(rows)
    if args.json:
        import json

        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
