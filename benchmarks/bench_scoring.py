"""Records per second of ``damperwatch evaluate`` and ``damperwatch score``, per detector.

A dataset of 2 km records at 140 km/h, 500 Hz (issue 11's record length) is
generated once; then, with the installed command in a child process:

``evaluate``  ``--detector D --max-records N --jobs J`` for N = 10 and 60 and J = 1, 2:
              wall time and CPU seconds of the process tree (user + system,
              workers included).  The per-record cost is the slope between the
              two sizes, so start-up (imports, model builds, figures) drops out.
``score``     ``--speed 140 --detector D --jobs J`` on 5 and 30 CSV files exported
              from the dataset (``dataset export``), J = 1, 2; same slope.

The machine is shared: every figure carries the load average; the
quiet-machine rate is *estimated* from the CPU-time slope (records per CPU
second, times the workers for J = 2 on 2 cores).

With ``--baseline REV`` every command also runs with the package of git revision
REV (``git archive``, on ``PYTHONPATH``), interleaved with this tree's, so the
two are compared in one run (e.g. ``--baseline 0fcc070``: before ``evaluate``
scored each record once instead of twice).

Usage: ``python benchmarks/bench_scoring.py [--detector rms kalman] [--part evaluate score]
[--baseline REV]``.

Measured 2026-12-16, 10:38 UTC (``--detector rms --part evaluate --baseline 0fcc070``,
load 5.0-6.1, 60 records): ``evaluate --detector rms --jobs 1`` CPU slope 14 ms per
record against 19 for 0fcc070 (which scored every record twice), 9.1 against 7.6
records/s whole command.  The ``--jobs 2`` CPU slopes are not usable: loky's workers
outlive the command, so ``wait4`` does not count all of their CPU.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_MAIN = "import sys; from damperwatch.cli import main; sys.exit(main(sys.argv[1:]))"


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


def cli(args: list[str], cwd: Path, code: Path | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the process tree) of ``damperwatch ARGS`` (package at ``code``)."""
    env = dict(os.environ, PYTHONPATH=str(code)) if code is not None else None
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
         "per_record_cpu": cpu_slope, "rate_estimate": jobs / cpu_slope, "load": load}
    print(f"{label:<32}{jobs:>5}{large:>8}{b[0]:>8.1f}{r['rate_wall']:>8.1f}"
          f"{1e3 * wall_slope:>10.0f}{1e3 * cpu_slope:>10.0f}{r['rate_estimate']:>10.1f}"
          f"{load:>7.1f}")
    return r


HEADER = (f"{'command, detector':<32}{'jobs':>5}{'records':>8}{'wall s':>8}{'rec/s':>8}"
          f"{'ms/rec':>10}{'CPU ms':>10}{'est/s':>10}{'load':>7}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--detector", nargs="+", default=["rms", "kalman"])
    parser.add_argument("--part", nargs="+", default=["evaluate", "score"],
                        choices=["evaluate", "score"])
    parser.add_argument("--baseline", metavar="REV",
                        help="also run every command with the package of this git revision")
    args = parser.parse_args(argv)
    print(f"evaluate / score throughput; {os.cpu_count()} CPU(s), load {_load():.1f}")
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        codes = {"new": ROOT}
        if args.baseline:
            codes[args.baseline] = baseline_tree(args.baseline, tmp)
        cli(["generate", "-o", "ds.h5", "--speeds", "140", "--realisations", "3",
             "--length", "2000", "--no-progress", "--seed", "3"], tmp)  # 75 records
        print(HEADER)
        print("(ms/rec, CPU ms: slope between the two sizes, start-up excluded; est/s: "
              "jobs / CPU slope, a quiet-machine estimate)")
        if "evaluate" in args.part:
            for det in args.detector:
                for jobs in (1, 2):
                    for name, code in codes.items():
                        runs = [cli(["evaluate", "ds.h5", "--detector", det, "--max-records",
                                     str(n), "--jobs", str(jobs), "-o",
                                     f"ev-{name}-{det}-{jobs}-{n}"], tmp, code)
                                for n in (10, 60)]
                        _row(f"evaluate {det}" + (f" ({name})" if args.baseline else ""),
                             10, 60, *runs, jobs, _load())
        if "score" in args.part:
            files = []
            for i in range(30):
                name = f"rec{i}.csv"
                cli(["dataset", "export", "ds.h5", "--index", str(i), "-o", name], tmp)
                files.append(name)
            for det in args.detector:
                for jobs in (1, 2):
                    for name, code in codes.items():
                        runs = [cli(["score", "--speed", "140", "--detector", det, "--json",
                                     "--jobs", str(jobs), *files[:n]], tmp, code)
                                for n in (5, 30)]
                        _row(f"score {det}" + (f" ({name})" if args.baseline else ""),
                             5, 30, *runs, jobs, _load())
    return 0


if __name__ == "__main__":
    sys.exit(main())
