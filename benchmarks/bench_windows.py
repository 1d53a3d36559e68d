"""Peak memory of reading a long CSV record: ``read_csv`` (whole file) against
``csvstream.iter_windows`` (blocks of rows, ``score --window``), side by side.

A record of ``--minutes`` at 1 kHz with four points and a logged speed is written
once per length (a synthetic signal: white noise, the content does not matter
for memory), then each reader runs in a fresh process and reports its peak
resident memory (``ru_maxrss``) above the interpreter's baseline, and its time.
Reading by windows must stay flat as the file grows; reading it whole grows with it.

Usage: ``python benchmarks/bench_windows.py [--minutes 5 20] [--window 1000]``.
Times depend on the machine's load; the memory figures do not.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import resource, sys, time
import numpy as np
from damperwatch.datasets.csvio import read_csv
from damperwatch.datasets.csvstream import iter_windows
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
path, how, window = sys.argv[1], sys.argv[2], float(sys.argv[3])
t = time.perf_counter()
if how == "whole":
    rec = read_csv(path)
    n = rec.n_samples
else:
    n = sum(w.record.n_samples for w in iter_windows(path, window))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(n, (peak - base) / 1024, time.perf_counter() - t)
"""


def write_record(path: Path, minutes: float, fs: float = 1000.0) -> int:
    """Write ``time_s,B11,B12,B21,B22,speed_kmh`` in pieces; returns the number of rows."""
    n = int(minutes * 60 * fs)
    rng = np.random.default_rng(0)
    with open(path, "w") as fh:
        fh.write("# vehicle_id: bench\ntime_s,B11,B12,B21,B22,speed_kmh\n")
        for a in range(0, n, 100_000):
            b = min(n, a + 100_000)
            t = np.arange(a, b) / fs
            table = np.column_stack([t, rng.normal(0, 1, (b - a, 4)),
                                     100 + 20 * np.sin(2 * np.pi * t / 600)])
            np.savetxt(fh, table, delimiter=",", fmt=["%.4f"] + ["%.6g"] * 5)
    return n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, nargs="+", default=[5.0, 20.0])
    ap.add_argument("--window", type=float, default=1000.0)
    args = ap.parse_args(argv)
    print(f"{'record':>10} {'rows':>9} {'file MB':>8} {'reader':>8} {'peak MB':>8} "
          f"{'time s':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        for minutes in args.minutes:
            path = Path(tmp) / f"r{minutes:g}.csv"
            t = time.perf_counter()
            n = write_record(path, minutes)
            size = path.stat().st_size / 1e6
            for how in ("whole", "windows"):
                out = subprocess.run([sys.executable, "-c", CHILD, str(path), how,
                                      str(args.window)], capture_output=True, text=True,
                                     check=True).stdout.split()
                rows, peak, seconds = int(out[0]), float(out[1]), float(out[2])
                assert rows == n, (rows, n)
                print(f"{minutes:>8g} m {n:>9d} {size:>8.1f} {how:>8} {peak:>8.1f} "
                      f"{seconds:>7.1f}")
            path.unlink()
            del t
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
