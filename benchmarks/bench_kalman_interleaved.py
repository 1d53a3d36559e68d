"""The Kalman detector before and now, record by record in turn: a ratio that survives load.

``bench_detectors.py`` times the detector of ``BEFORE_REVISION`` and this
checkout each in a fresh process, one after the other; on a machine shared
with other jobs the load changes between the two (three runs of it in round
kspeed2 gave warm ratios of 1.02x, 1.10x and 1.29x for one pair of versions).
Here two worker processes, one per version, stay up and score the same
records in turn, the order swapped every record (before, now; now, before;
...), so that both see the same load within seconds.  Each worker's first
record is its cold call (left out); the others are warm (2 km hard-condition
records at 140 km/h, 500 Hz, as in ``bench_detectors.py``).  Prints the
median wall and CPU time per warm record of each, the median of the
per-record ratios, and whether every verdict agrees.

Usage: ``python benchmarks/bench_kalman_interleaved.py [--before REV] [--records N]``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_detectors import BEFORE_REVISION

#: One worker: builds the records and the detector, then scores the record whose index
#: it reads on each line of stdin and prints (wall s, CPU s, damper, remaining fraction).
_WORKER = r"""
import json, sys, time
from damperwatch.datasets.generate import record_for
from damperwatch.detectors.evaluation import hard_conditions_spec
from damperwatch.detectors.registry import make_detector
n, seed = int(sys.argv[1]), int(sys.argv[2])
spec = hard_conditions_spec(speeds=(140.0,), speed_error=0.0, realisations=n, seed=seed)
records = [record_for(spec, i) for i in range(n)]
from damperwatch.detectors import kalman
det = make_detector("kalman").fit(None)
print("ready", kalman.__file__, flush=True)
for line in sys.stdin:
    rec = records[int(line)]
    start, start_cpu = time.perf_counter(), time.process_time()
    verdict = det.detect([rec])[0]
    print(json.dumps([time.perf_counter() - start, time.process_time() - start_cpu,
                      verdict.damper, verdict.remaining_fraction]), flush=True)
"""


def _start(root: str, n: int, seed: int) -> subprocess.Popen:
    """A worker on the package under ``root`` (run there: ``python -c`` puts the working
    directory first on the path)."""
    env = {**os.environ, "PYTHONPATH": root}
    proc = subprocess.Popen([sys.executable, "-c", _WORKER, str(n), str(seed)], env=env,
                            cwd=root, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    ready = proc.stdout.readline().split()
    if not ready or ready[0] != "ready" or not Path(ready[1]).is_relative_to(root):
        raise RuntimeError(f"a benchmark worker did not start on {root}: {ready}")
    return proc


def _score(proc: subprocess.Popen, i: int) -> list:
    proc.stdin.write(f"{i}\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default=BEFORE_REVISION,
                        help=f"git revision of 'before' (default {BEFORE_REVISION})")
    parser.add_argument("--records", type=int, default=16,
                        help="records scored by each version, the first one cold (default 16)")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    here = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(here), "archive", args.before,
                                  "damperwatch"], capture_output=True, check=True).stdout
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(tmp, filter="data")
        workers = {"before": _start(tmp, args.records, args.seed),
                   "now": _start(str(here), args.records, args.seed)}
        runs: dict[str, list] = {"before": [], "now": []}
        try:
            for i in range(args.records):
                order = ("before", "now") if i % 2 == 0 else ("now", "before")
                for key in order:
                    runs[key].append(_score(workers[key], i))
        finally:
            for proc in workers.values():
                proc.stdin.close()
                proc.wait()
    out: dict = {"before_revision": args.before, "records": args.records, "seed": args.seed}
    print(f"kalman, {args.records} hard-condition 2 km records at 140 km/h scored in turn by "
          f"{args.before} and this checkout (order swapped every record):")
    for key in ("before", "now"):
        warm = runs[key][1:]
        out[key] = {"cold_s": runs[key][0][0],
                    "warm_s": statistics.median(r[0] for r in warm),
                    "warm_cpu_s": statistics.median(r[1] for r in warm)}
        print(f"  {key:8s} cold {out[key]['cold_s']:.3f} s, warm {out[key]['warm_s']:.3f} s "
              f"(CPU {out[key]['warm_cpu_s']:.3f} s), median of {len(warm)}")
    ratio = [b[0] / n[0] for b, n in zip(runs["before"][1:], runs["now"][1:])]
    ratio_cpu = [b[1] / n[1] for b, n in zip(runs["before"][1:], runs["now"][1:])]
    same = all(b[2:] == n[2:] for b, n in zip(runs["before"], runs["now"]))
    out.update(speedup_warm=statistics.median(ratio), speedup_warm_cpu=statistics.median(ratio_cpu),
               speedup_warm_range=[min(ratio), max(ratio)], same_verdicts=same)
    print(f"  speed-up per warm record: median {out['speedup_warm']:.2f}x (range "
          f"{min(ratio):.2f}-{max(ratio):.2f}), CPU {out['speedup_warm_cpu']:.2f}x; "
          f"same verdicts and severities: {same}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
