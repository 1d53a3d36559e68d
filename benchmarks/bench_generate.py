"""Dataset generation throughput, where the time goes, file size and peak memory.

Records: 2 km at 140 km/h, 500 Hz, five channels (25 715 samples each), the
default damper grid (healthy + four dampers x five levels).

1. Per-record costs in this process: simulation (``record_for``), chunk
   encoding (shuffle + deflate 1, or none), and the parent's write.
2. End-to-end ``generate`` with 1 and 2 workers, gzip and none, including
   writing and worker start-up ("cold") and with warm workers; IPC and
   scheduling overhead = measured time minus the ideal ``n * (sim + enc) / jobs``.
3. The baseline a researcher would write: a loop calling ``simulate`` and
   assigning ``dset[i] = acc`` to an h5py dataset with h5py's own gzip filter.
4. Peak memory (RSS of the process tree, sampled from /proc) for 100 and 2000
   records: flat memory means the same peak for both.

Usage: ``python benchmarks/bench_generate.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from damperwatch.datasets import DatasetSpec, generate, record_for
from damperwatch.datasets.store import DatasetWriter, encode_chunk
from damperwatch.simulators import DamperState, TrackSettings, simulate


def spec_for(n_records: int, seed: int = 0) -> DatasetSpec:
    """A 140 km/h, 2 km, 500 Hz dataset of about ``n_records`` records (21 per realisation)."""
    return DatasetSpec(speeds=(140.0,), length=2000.0, fs=500.0, seed=seed,
                       realisations=max(1, round(n_records / 21)))


def component_costs(n: int, tmp: Path) -> dict:
    """Median per-record seconds of simulating, encoding and writing, in this process."""
    spec = spec_for(n)
    record_for(spec, 0)  # warm the caches and imports
    sims, encs, nones, chunks = [], [], [], []
    for i in range(n):
        t0 = time.perf_counter()
        rec = record_for(spec, i % spec.n_records)
        t1 = time.perf_counter()
        chunk = encode_chunk(rec.accelerations, spec.max_samples, "gzip")
        t2 = time.perf_counter()
        encode_chunk(rec.accelerations, spec.max_samples, "none")
        t3 = time.perf_counter()
        sims.append(t1 - t0)
        encs.append(t2 - t1)
        nones.append(t3 - t2)
        chunks.append((i, chunk, tuple(rec.metadata["labels"].values())))
    path = tmp / "write.h5"
    writer = DatasetWriter.create(path, spec, "gzip")
    t0 = time.perf_counter()
    for i, chunk, labels in chunks:
        writer.write(i, chunk, labels)
    writer.commit()
    t_write = (time.perf_counter() - t0) / n
    writer.close()
    raw = 4 * len(spec.channels) * spec.max_samples
    return {"simulate": float(np.median(sims)), "encode_gzip": float(np.median(encs)),
            "encode_none": float(np.median(nones)), "write": t_write,
            "gzip_ratio": float(np.mean([len(c[1]) for c in chunks]) / raw)}


def end_to_end(n: int, jobs: int, compression: str, tmp: Path, warm: bool) -> dict:
    spec = spec_for(n)
    path = tmp / f"e2e_{jobs}_{compression}_{warm}.h5"
    if warm and jobs > 1:  # start the worker pool and import the simulator in it
        generate(spec_for(21, seed=99), tmp / "warm.h5", n_jobs=jobs, overwrite=True,
                 progress=False)
    t0 = time.perf_counter()
    generate(spec, path, n_jobs=jobs, overwrite=True, progress=False, compression=compression)
    elapsed = time.perf_counter() - t0
    return {"records": spec.n_records, "seconds": elapsed, "rate": spec.n_records / elapsed,
            "bytes_per_record": path.stat().st_size / spec.n_records}


def baseline(n: int, tmp: Path) -> dict:
    """The straightforward loop: simulate, then h5py's gzip filter on assignment."""
    spec = spec_for(n)
    states = spec.states
    t0 = time.perf_counter()
    with h5py.File(tmp / "baseline.h5", "w") as f:
        dset = f.create_dataset("acc", (spec.n_records, 5, spec.max_samples), "f4",
                                chunks=(1, 5, spec.max_samples), compression="gzip",
                                compression_opts=1, shuffle=True)
        for i in range(spec.n_records):
            state = states[i // spec.realisations]
            rec = simulate(140.0, DamperState({c: state.level for c in state.corners}),
                           track=TrackSettings(length=2000.0), seed=i)
            dset[i, :, :rec.n_samples] = rec.accelerations
    elapsed = time.perf_counter() - t0
    return {"records": spec.n_records, "seconds": elapsed, "rate": spec.n_records / elapsed}


def _tree_rss(root: int) -> tuple[int, int]:
    """(RSS of ``root``, RSS of ``root`` and all its descendants) [bytes]."""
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
    return rss(root), total


_CHILD = """
import sys
from damperwatch.datasets import DatasetSpec, generate
n, jobs, path = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
spec = DatasetSpec(speeds=(140.0,), length=2000.0, fs=500.0, realisations=max(1, round(n / 21)))
generate(spec, path, n_jobs=jobs, overwrite=True, progress=False)
"""


def peak_memory(n: int, jobs: int, tmp: Path) -> dict:
    """Run a generation in a child process and sample its process tree's RSS."""
    out = tmp / f"mem_{n}.h5"
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(n), str(jobs), str(out)])
    peak_parent = peak_total = 0
    while proc.poll() is None:
        parent, total = _tree_rss(proc.pid)
        peak_parent, peak_total = max(peak_parent, parent), max(peak_total, total)
        time.sleep(0.05)
    if proc.returncode != 0:
        raise RuntimeError(f"memory child failed with exit code {proc.returncode}")
    return {"records": 21 * max(1, round(n / 21)), "parent_mb": peak_parent / 1e6,
            "tree_mb": peak_total / 1e6}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer records (about 1 minute)")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    n = 84 if args.quick else 210
    mem_sizes = (105, 420) if args.quick else (105, 2016)
    print(f"damperwatch dataset generation, 2 km at 140 km/h, 500 Hz, 5 channels; "
          f"{os.cpu_count()} CPU(s)")
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        c = component_costs(21 if args.quick else 42, tmp)
        results["components"] = c
        print("\nper record, in one process (median):")
        print(f"  simulate (record_for)          {c['simulate'] * 1e3:7.1f} ms")
        print(f"  encode: shuffle + deflate 1    {c['encode_gzip'] * 1e3:7.1f} ms "
              f"(chunk {c['gzip_ratio']:.0%} of raw float32)")
        print(f"  encode: none                   {c['encode_none'] * 1e3:7.1f} ms")
        print(f"  write in the parent            {c['write'] * 1e3:7.2f} ms")
        print(f"  -> ideal rate, 2 workers: gzip {2 / (c['simulate'] + c['encode_gzip']):.0f} "
              f"rec/s, none {2 / (c['simulate'] + c['encode_none']):.0f} rec/s "
              "(the simulator alone caps it at "
              f"{2 / c['simulate']:.0f} rec/s)")

        base = baseline(n, tmp)
        results["baseline"] = base
        print(f"\nbaseline loop (simulate + h5py gzip assignment, 1 process): "
              f"{base['rate']:6.1f} rec/s ({base['records']} records)")
        print(f"\n{'generate':<32}{'records':>8}{'seconds':>9}{'rec/s':>8}{'x baseline':>12}"
              f"{'kB/rec':>8}{'overhead':>10}")
        results["generate"] = []
        for jobs, compression, warm in ((1, "gzip", True), (2, "gzip", False),
                                        (2, "gzip", True), (2, "none", True)):
            r = end_to_end(n, jobs, compression, tmp, warm)
            ideal = r["records"] * (c["simulate"] + c[f"encode_{compression}"]) / jobs
            r.update(jobs=jobs, compression=compression, warm=warm,
                     overhead=r["seconds"] / ideal - 1)
            results["generate"].append(r)
            label = f"{jobs} worker(s), {compression}, {'warm' if warm else 'cold'}"
            print(f"  {label:<30}{r['records']:>8}{r['seconds']:>9.2f}{r['rate']:>8.1f}"
                  f"{r['rate'] / base['rate']:>12.2f}{r['bytes_per_record'] / 1e3:>8.0f}"
                  f"{r['overhead']:>10.0%}")
        print("  overhead = time beyond n * (simulate + encode) / workers: writing, IPC, "
              "scheduling, start-up")

        print("\npeak memory, 2 workers (RSS sampled every 50 ms):")
        results["memory"] = []
        for size in mem_sizes:
            m = peak_memory(size, 2, tmp)
            results["memory"].append(m)
            print(f"  {m['records']:>5} records: writer process {m['parent_mb']:6.0f} MB, "
                  f"whole process tree {m['tree_mb']:6.0f} MB")
        target = max(r["rate"] for r in results["generate"] if r["jobs"] == 2)
        print(f"\nissue target: >= 200 rec/s on 2 cores including writing; best measured "
              f"{target:.0f} rec/s")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
