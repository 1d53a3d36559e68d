"""Dataset generation throughput, where the time goes, file size and peak memory.

Records: 2 km at 140 km/h, 500 Hz, five channels (25 715 samples each), the
default damper grid (healthy + four dampers x five levels).

1. Per-record costs in this process: simulation (``record_for``), chunk
   encoding (shuffle + deflate, or none), and the parent's write.
2. The baseline a researcher would write: a loop calling ``simulate`` and
   assigning ``dset[i] = acc`` to an h5py dataset with h5py's gzip filter.
3. End-to-end generation with 1 and 2 workers, gzip and none, including
   writing; "cold" includes starting the workers (importing scipy in each).
   The worker-side simulate and encode seconds are summed, so the rest --
   writing, IPC, scheduling, idle workers -- is measured, not guessed.
4. The storage pipeline alone: workers re-encode a real record instead of
   simulating, so the rate shows what encoding + IPC + writing sustain once
   the simulator is faster.
5. Peak memory (RSS of the process tree, sampled from /proc) for 100 and 2000
   records: flat memory means the same peak for both.

Usage: ``python benchmarks/bench_generate.py [--quick] [--json FILE]``.  The
figures depend on the machine's load: run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

import h5py
import numpy as np

from damperwatch.datasets import DatasetSpec, record_for
from damperwatch.datasets.generate import fill
from damperwatch.datasets.schema import encode_chunk
from damperwatch.datasets.writer import DatasetWriter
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
    writer = DatasetWriter.create(tmp / "write.h5", spec, "gzip")
    t0 = time.perf_counter()
    for i, chunk, labels in chunks:
        writer.write(i, chunk, labels, zlib.crc32(chunk))
    writer.commit()
    t_write = (time.perf_counter() - t0) / n
    writer.close()
    raw = 4 * len(spec.channels) * spec.max_samples
    return {"simulate": float(np.median(sims)), "encode_gzip": float(np.median(encs)),
            "encode_none": float(np.median(nones)), "write": t_write,
            "gzip_ratio": float(np.mean([len(c[1]) for c in chunks]) / raw)}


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


def _timed_fill(spec: DatasetSpec, path: Path, jobs: int, compression: str, task=None) -> dict:
    path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    with DatasetWriter.create(path, spec, compression) as writer:
        totals = fill(writer, n_jobs=jobs, task=task)
        writer.finish()
    elapsed = time.perf_counter() - t0
    busy = (totals["simulate"] + totals["encode"]) / jobs
    return {"records": spec.n_records, "seconds": elapsed, "rate": spec.n_records / elapsed,
            "simulate_s": totals["simulate"], "encode_s": totals["encode"],
            "other_s": elapsed - busy, "bytes_per_record": path.stat().st_size / spec.n_records}


def _stand_in(spec, indices, compression):
    """Worker task without simulation: Gaussian data of a record's size, then the real
    chunk work (encode, checksum, return).  Only the encoding is timed."""
    out, t_enc = [], 0.0
    n = spec.n_samples(140.0)
    for index in indices:
        acc = np.random.default_rng(index).standard_normal((len(spec.channels), n),
                                                          dtype=np.float32)
        t0 = time.perf_counter()
        chunk = encode_chunk(acc, spec.max_samples, compression)
        out.append((int(index), chunk, STAND_IN_LABELS, zlib.crc32(chunk)))
        t_enc += time.perf_counter() - t0
    return out, {"simulate": 0.0, "encode": t_enc, "records": len(indices)}


#: A label row for the stand-in records (any valid row will do).
STAND_IN_LABELS = tuple(0 if kind[0] in "fi" else b"none"
                        for kind, _, _ in __import__("damperwatch.datasets.labels", fromlist=["x"])
                        .LABEL_COLUMNS.values())


def pipeline_capacity(n: int, jobs: int, compression: str, tmp: Path,
                      batch_size: int | None = None) -> dict:
    """Records/s of encode + IPC + write when the simulation costs nothing."""
    spec = spec_for(n)
    path = tmp / f"pipe_{jobs}_{compression}.h5"
    path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    with DatasetWriter.create(path, spec, compression) as writer:
        totals = fill(writer, n_jobs=jobs, task=_stand_in, batch_size=batch_size)
        writer.finish()
    elapsed = time.perf_counter() - t0
    return {"records": spec.n_records, "seconds": elapsed, "rate": spec.n_records / elapsed,
            "encode_ms": 1e3 * totals["encode"] / totals["records"]}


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
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(n), str(jobs), str(out)])
    peak_parent = peak_total = 0
    while proc.poll() is None:
        parent, total = _tree_rss(proc.pid)
        peak_parent, peak_total = max(peak_parent, parent), max(peak_total, total)
        time.sleep(0.05)
    if proc.returncode != 0:
        raise RuntimeError(f"memory child failed with exit code {proc.returncode}")
    records = 21 * max(1, round(n / 21))
    return {"records": records, "parent_mb": peak_parent / 1e6, "tree_mb": peak_total / 1e6,
            "rate": records / (time.perf_counter() - t0)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer records (a few minutes)")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    n = 84 if args.quick else 210
    mem_sizes = (105, 420) if args.quick else (105, 2016)
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"damperwatch dataset generation, 2 km at 140 km/h, 500 Hz, 5 channels; "
          f"{os.cpu_count()} CPU(s), load average {load:.1f} at start")
    results: dict = {}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        c = component_costs(21 if args.quick else 42, tmp)
        results["components"] = c
        print("\nper record, in one process (median):")
        print(f"  simulate (record_for)          {c['simulate'] * 1e3:7.1f} ms")
        print(f"  encode: shuffle + deflate      {c['encode_gzip'] * 1e3:7.1f} ms "
              f"(chunk {c['gzip_ratio']:.0%} of raw float32)")
        print(f"  encode: none                   {c['encode_none'] * 1e3:7.1f} ms")
        print(f"  write in the parent            {c['write'] * 1e3:7.2f} ms")
        print(f"  -> ceiling on 2 cores: gzip {2 / (c['simulate'] + c['encode_gzip']):.0f} "
              f"rec/s, none {2 / (c['simulate'] + c['encode_none']):.0f} rec/s; the simulator "
              f"alone caps it at {2 / c['simulate']:.0f} rec/s")

        base = baseline(n, tmp)
        results["baseline"] = base
        print(f"\nbaseline loop (simulate + h5py gzip assignment, 1 process): "
              f"{base['rate']:6.1f} rec/s ({base['records']} records)")

        print(f"\n{'generate':<28}{'records':>8}{'s':>7}{'rec/s':>7}{'x base':>8}{'kB/rec':>8}"
              f"{'sim s':>7}{'enc s':>7}{'other s':>9}")
        results["generate"] = []
        runs = [(1, "gzip", "in-process"), (2, "gzip", "cold"), (2, "gzip", "warm"),
                (2, "none", "warm")]
        for jobs, compression, note in runs:
            r = _timed_fill(spec_for(n), tmp / f"e2e_{jobs}_{compression}.h5", jobs, compression)
            r.update(jobs=jobs, compression=compression, note=note)
            results["generate"].append(r)
            label = f"{jobs} worker(s), {compression}, {note}"
            print(f"  {label:<26}{r['records']:>8}{r['seconds']:>7.1f}{r['rate']:>7.1f}"
                  f"{r['rate'] / base['rate']:>8.2f}{r['bytes_per_record'] / 1e3:>8.0f}"
                  f"{r['simulate_s']:>7.1f}{r['encode_s']:>7.1f}{r['other_s']:>9.1f}")
        print("  sim s / enc s: worker seconds summed; other s = wall - (sim + enc) / workers "
              "(writing, IPC, scheduling, start-up, idle)")

        print("\nstorage pipeline alone (no simulation; encode + IPC + write of real chunks):")
        results["pipeline"] = []
        for jobs, compression in ((2, "gzip"), (2, "none")):
            r = pipeline_capacity(4 * n, jobs, compression, tmp)
            r.update(jobs=jobs, compression=compression)
            results["pipeline"].append(r)
            print(f"  {jobs} workers, {compression:<4}: {r['rate']:7.0f} rec/s "
                  f"({r['records']} records in {r['seconds']:.1f} s)")

        print("\npeak memory, 2 workers, gzip (RSS sampled every 50 ms):")
        results["memory"] = []
        for size in mem_sizes:
            m = peak_memory(size, 2, tmp)
            results["memory"].append(m)
            print(f"  {m['records']:>5} records: writer process {m['parent_mb']:6.0f} MB, "
                  f"whole process tree {m['tree_mb']:6.0f} MB ({m['rate']:.0f} rec/s incl. "
                  "start-up)")
        best = max(r["rate"] for r in results["generate"] if r["jobs"] == 2)
        print(f"\nissue target: >= 200 rec/s on 2 cores including writing; measured "
              f"{best:.0f} rec/s end to end, bounded by the simulator's "
              f"{c['simulate'] * 1e3:.0f} ms per record; the storage pipeline alone sustains "
              f"{results['pipeline'][0]['rate']:.0f} rec/s (gzip)")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
