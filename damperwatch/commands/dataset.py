"""``damperwatch dataset info|export|verify``: inspect a dataset file, export a record."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``dataset`` parser and its subcommands.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The ``damperwatch`` parser's subcommands.
    """
    p = subparsers.add_parser(
        "dataset", help="inspect a dataset file or export one of its records",
        description="Inspect a dataset file written by damperwatch generate.")
    sub = p.add_subparsers(dest="action", metavar="ACTION", parser_class=type(p))
    sub.required = True
    info = sub.add_parser("info", help="completeness, settings and counts per label "
                                       "(exit 1 if the file is incomplete)")
    info.add_argument("file", metavar="FILE.h5")
    export = sub.add_parser("export", help="write one record as CSV (time_s,B,B11,...)")
    export.add_argument("file", metavar="FILE.h5")
    export.add_argument("--index", type=int, required=True, metavar="I", help="record index")
    export.add_argument("-o", "--output", required=True, metavar="FILE.csv")
    export.add_argument("--overwrite", action="store_true", help="replace an existing CSV file")
    verify = sub.add_parser("verify", help="check every record's checksum and regenerate some "
                                           "records from their seed and index")
    verify.add_argument("file", metavar="FILE.h5")
    verify.add_argument("--records", type=int, default=5, metavar="N",
                        help="how many records, spread over the file (default 5)")
    p.set_defaults(run=run)


def _info(path: str) -> int:
    from pathlib import Path

    import numpy as np

    from damperwatch.datasets.store import FORMAT, open_dataset

    with open_dataset(path, allow_incomplete=True) as ds:
        n, done = len(ds), ds.n_done
        size = Path(path).stat().st_size
        how = "was killed" if ds.killed else "was interrupted"
        status = "complete" if ds.complete else (
            f"INCOMPLETE: {done} of {n} records written (the generation {how}); run "
            "the same generate command again to finish it")
        print(f"{path}: {status}")
        print(f"format {FORMAT} v{ds._file.attrs['format_version']}, written by damperwatch "
              f"{ds.version}; compression {ds.compression}; {size / 1e6:.1f} MB"
              + (f" ({size / done / 1e3:.0f} kB per record)" if done else ""))
        print(f"fs {ds.fs:g} Hz; channels {', '.join(ds.channels)}; units {ds.units}")
        if done:
            lab = {k: v[ds.done] for k, v in ds.labels.items()}
            print(f"samples per record {lab['n_samples'].min()}-{lab['n_samples'].max()}; "
                  f"lead-in {lab['analysis_start'].min():.2f}-{lab['analysis_start'].max():.2f} s "
                  "(excluded from statistics)")
        print("settings:")
        for line in ds.spec.summary().splitlines():
            print(f"  {line}")
        for column in ("failed", "level", "speed_kmh", "synthesis"):
            counts = ds.counts(column)
            if len(counts) > 12:
                values = ds.labels[column][ds.done]
                print(f"{column}: {len(counts)} values in [{np.min(values):g}, "
                      f"{np.max(values):g}]")
                continue
            shown = ", ".join(f"{k if isinstance(k, str) else f'{k:g}'}: {v}"
                              for k, v in counts.items())
            print(f"records per {column}: {shown}")
        return 0 if ds.complete else 1


def _export(args: argparse.Namespace) -> int:
    from damperwatch.datasets.csvio import export_csv

    record = export_csv(args.file, args.index, args.output, overwrite=args.overwrite)
    labels = record.metadata["labels"]
    print(f"wrote {args.output}: record {args.index} ({labels['failed']} at level "
          f"{labels['level']:g}, {labels['speed_kmh']:g} km/h, sigma "
          f"{labels['sigma'] * 1e3:.2f} mm), {record.n_samples} samples at {record.fs:g} Hz")
    print(f"the first {record.analysis_start:.2f} s are lead-in; the speed and the lead-in are "
          f"in its '# key: value' lines, which read_csv and damperwatch score read back")
    return 0


def _verify(args: argparse.Namespace) -> int:
    import zlib

    import numpy as np

    from damperwatch.datasets.generate import record_for
    from damperwatch.datasets.store import open_dataset
    from damperwatch.exceptions import DamperwatchError, ParameterError

    if args.records < 1:
        raise ParameterError(f"--records must be >= 1, got {args.records}")
    with open_dataset(args.file, allow_incomplete=True) as ds:
        done = np.flatnonzero(ds.done)
        picks = np.unique(done[np.linspace(0, done.size - 1, min(args.records, done.size))
                               .round().astype(int)]) if done.size else done
        for i in picks:
            stored = ds.record(int(i))
            fresh = record_for(ds.spec, int(i))
            same = np.array_equal(stored.accelerations,
                                  fresh.accelerations.astype(np.float32).astype(np.float64))
            if not same or stored.metadata["labels"] != fresh.metadata["labels"]:
                raise DamperwatchError(
                    f"record {i} of {args.file} differs from its regeneration (another "
                    "simulator version, or a damaged file)")
        crcs = ds._file["chunk_crc32"][()]
        acc = ds._file["accelerations"].id
        damaged = [int(i) for i in done
                   if zlib.crc32(acc.read_direct_chunk((int(i), 0, 0))[1]) != int(crcs[i])]
        if damaged:
            raise DamperwatchError(
                f"{args.file}: the stored bytes of record(s) {damaged[:10]} do not match their "
                "checksums (a damaged file); regenerate it with --overwrite")
        print(f"{args.file}: the checksums of all {done.size} records match; "
              f"{picks.size} record(s) {picks.tolist()} regenerate exactly from "
              f"seed {ds.spec.seed} and their index")
    return 0


def run(args: argparse.Namespace) -> int:
    """Dispatch to the subcommand.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        Exit status (0 success, 2 user error).
    """
    if args.action == "info":
        return _info(args.file)
    if args.action == "export":
        return _export(args)
    return _verify(args)
