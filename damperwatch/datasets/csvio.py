"""Recorded accelerations as CSV: ``time_s,B,B11,B12,B21,B22`` (s; m/s^2).

Format: comma-separated, ``.`` as the decimal point, one header line naming
the columns, then one row per sample.  ``time_s`` [s] is optional when the
sampling rate is given; any subset of the points B, B11, B12, B21, B22 may be
present; other names are mapped with ``columns=``.  A ``speed_kmh`` column
[km/h] is the logged running speed per sample (``Record.speed_trace``).  Lines
starting with ``#`` are comments; before the header, ``# key: value`` lines
are metadata (``METADATA_KEYS``: speed, lead-in, vehicle id, start time ...)
that :func:`write_csv` writes and :func:`read_csv` reads back.
:func:`read_csv` rejects a malformed file with one specific message per
problem (see ``docs/datasets.md``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from damperwatch.atomic import atomic_output
from damperwatch.exceptions import InputDataError, SamplingRateError
from damperwatch.records import Record
from damperwatch.simulators.dofs import POINTS

__all__ = [
    "FRAME_BAND_HZ",
    "GRAVITY",
    "MAX_ABS_ACCELERATION",
    "MAX_BYTES",
    "METADATA_KEYS",
    "MIN_DURATION",
    "SPEED_COLUMN",
    "TIME_COLUMN",
    "export_csv",
    "parse_metadata",
    "read_csv",
    "write_csv",
]

TIME_COLUMN = "time_s"
#: Column of the logged running speed [km/h], one value per sample.
SPEED_COLUMN = "speed_kmh"
#: ``# key: value`` metadata lines read back by :func:`read_csv`: key -> meaning.
#: Numbers are checked; other keys are kept as text in ``metadata["header"]``.
METADATA_KEYS: dict[str, str] = {
    "speed_kmh": "constant running speed [km/h] (a speed_kmh column overrides it)",
    "analysis_start_s": "lead-in [s] left out of statistics",
    "vehicle_id": "which vehicle or bogie recorded the file",
    "start_time": "when the record starts (ISO 8601)",
    "failed": "the damper that failed (simulated records: the truth)",
    "damping_fractions": "remaining damping per corner (simulated records)",
    "source": "what produced the file",
}
_NUMERIC_METADATA = ("speed_kmh", "analysis_start_s")
_POINTS = POINTS
#: Standard gravity [m/s^2], for ``units="g"``.
GRAVITY = 9.80665
#: Largest credible bogie-frame acceleration [m/s^2] (about 50 g); above it the
#: units or the sensor scaling are wrong.
MAX_ABS_ACCELERATION = 500.0
#: A channel mean above this [m/s^2] is a static offset (gravity, sensor bias)
#: that would dominate the RMS the detectors use.
MAX_OFFSET = 0.5
#: Top of the band the detectors analyse when the speed is unknown [Hz]: twice
#: the frame pitch mode (7.5 Hz; bounce 4.8 Hz, roll 6.9 Hz).  With a speed,
#: the track excitation up to V / 3 m counts too.
FRAME_BAND_HZ = 15.0
_SHORTEST_WAVELENGTH = 3.0
#: Samples per period of the highest analysed frequency (the simulator's rule).
_SAMPLES_PER_PERIOD = 4.0
#: Shortest record analysed by default [s]: some 70 periods of the frame bounce.
MIN_DURATION = 15.0
#: Largest relative deviation of a time step from the mean step.
_TIME_TOLERANCE = 0.01
_UNITS = {"m/s2": 1.0, "m/s^2": 1.0, "g": GRAVITY}


def _metadata_lines(record: Record, extra: Mapping[str, object] | None) -> list[str]:
    meta: dict[str, object] = {}
    if record.speed_trace is None and record.speed_kmh is not None:
        meta["speed_kmh"] = f"{record.speed_kmh:.9g}"
    if record.analysis_start > 0:
        meta["analysis_start_s"] = f"{record.analysis_start:.9g}"
    for key in ("vehicle_id", "start_time"):
        if key in record.metadata:
            meta[key] = record.metadata[key]
    meta.update(extra or {})
    lines = []
    for key, value in meta.items():
        text = str(value)
        if not key.replace("_", "").isalnum() or "\n" in text or "\r" in text:
            raise InputDataError(f"metadata {key!r}: keys are words, values one line")
        lines.append(f"# {key}: {text}")
    return lines


def write_csv(record: Record, path: str | os.PathLike, overwrite: bool = True,
              metadata: Mapping[str, object] | None = None) -> None:
    """Write a record as CSV: ``# key: value`` metadata, ``time_s``, one column per point.

    The metadata lines carry the speed (``speed_kmh``, for a constant speed),
    the lead-in (``analysis_start_s``), ``vehicle_id`` and ``start_time`` from
    ``record.metadata``, then ``metadata``; a record with a ``speed_trace``
    gets a ``speed_kmh`` column instead.  :func:`read_csv` reads all of it back.

    Parameters
    ----------
    record : Record
        Accelerations [m/s^2], shape (n_channels, n_samples).
    path : path-like
        Output file; written atomically (complete or not at all).
    overwrite : bool
        Replace an existing file (default True).
    metadata : mapping of str to object, optional
        More ``# key: value`` lines (keys are words; values one line of text).
    """
    columns = [record.time, record.accelerations.T]
    names = [TIME_COLUMN, *record.channels]
    if record.speed_trace is not None:
        columns.append(record.speed_trace)
        names.append(SPEED_COLUMN)
    table = np.column_stack(columns)
    header = "\n".join([*_metadata_lines(record, metadata), ",".join(names)])
    with atomic_output(path, overwrite) as tmp:
        np.savetxt(tmp, table, delimiter=",", header=header, comments="", fmt="%.9g")


def parse_metadata(text_lines: Sequence[tuple[int, str]], where: str = "CSV file"
                   ) -> dict[str, object]:
    """``# key: value`` lines before the header, as a dict (numbers checked).

    Parameters
    ----------
    text_lines : sequence of (int, str)
        ``(line number, line)`` of the comment lines before the header.
    where : str
        How messages name the file.

    Returns
    -------
    dict
        Keys of ``METADATA_KEYS`` with their values (``speed_kmh`` and
        ``analysis_start_s`` as float), and any other ``key: value`` as text.

    Raises
    ------
    InputDataError
        A speed that is not a number > 0, a lead-in that is not a number >= 0,
        or a key given twice (naming the line).
    """
    out: dict[str, object] = {}
    for lineno, line in text_lines:
        body = line.lstrip()[1:].strip()
        key, sep, value = body.partition(":")
        key, value = key.strip(), value.strip()
        if not sep or not key or not key.replace("_", "").isalnum():
            continue  # a plain comment
        if key in out:
            raise InputDataError(f"{where}: line {lineno} gives '# {key}:' a second time")
        if key in _NUMERIC_METADATA:
            low = 0.0 if key == "analysis_start_s" else None
            try:
                number = float(value)
            except ValueError:
                number = math.nan
            if not math.isfinite(number) or (number < 0 if low == 0.0 else number <= 0):
                bound = ">= 0 s" if low == 0.0 else "> 0 km/h"
                raise InputDataError(f"{where}: line {lineno}, '# {key}: {_quote(value)[1:-1]}'"
                                     f" must be a number {bound}")
            out[key] = number
        else:
            out[key] = value
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check_arguments(fs, columns, units, speed_kmh, min_duration, required, analysis_start,
                     time_column=None):
    if units not in _UNITS:
        raise InputDataError(f"units must be 'm/s2' or 'g', got {units!r}")
    for name, value in (("fs", fs), ("speed_kmh", speed_kmh)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not math.isfinite(value) or value <= 0):
            raise InputDataError(f"{name} must be a positive number, got {value!r}")
    for name, value in (("min_duration", min_duration), ("analysis_start", analysis_start)):
        if value is None and name == "analysis_start":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value) or value < 0:
            raise InputDataError(f"{name} must be a number >= 0 s, got {value!r}")
    columns = dict(columns or {})
    if time_column is not None:
        if not isinstance(time_column, str) or not time_column.strip():
            raise InputDataError(f"time_column must be a column name, got {time_column!r}")
        if columns.get(time_column, TIME_COLUMN) != TIME_COLUMN:
            raise InputDataError(f"column {time_column!r} is mapped to "
                                 f"{columns[time_column]!r} and named the time column")
        columns[time_column] = TIME_COLUMN
    targets = (TIME_COLUMN, SPEED_COLUMN, *_POINTS)
    bad = {k: v for k, v in columns.items() if v is not None and v not in targets}
    if bad:
        raise InputDataError(
            f"columns= maps to unknown name(s) {bad}; targets are {list(targets)} or None "
            "(ignore the column)")
    required = tuple(required or ())
    bad = [r for r in required if r not in _POINTS]
    if bad:
        raise InputDataError(f"required names unknown point(s) {bad}; points are {list(_POINTS)}")
    return columns, required


def _first_bad_cell(rows: Sequence[tuple[int, str]], names: Sequence[str]) -> str:
    """Message naming the first line that np.loadtxt could not parse."""
    for lineno, line in rows:
        fields = line.split(",")
        if len(fields) != len(names):
            return (f"line {lineno} has {len(fields)} fields but the header has {len(names)} "
                    f"({_quote(','.join(names))[1:-1]})")
        for name, field in zip(names, fields):
            if not field.strip():
                return f"line {lineno}, column {name!r} is empty; every cell needs a number"
            if not _is_number(field):
                return f"line {lineno}, column {name!r}: {_quote(field.strip())} is not a number"
    return "the data could not be parsed as numbers"


#: Largest CSV file read [bytes] (2 GB: hours of 5 channels at 1 kHz); a bigger
#: file, or an endless one such as /dev/zero, is refused before it is read.
MAX_BYTES = 2 * 1024 ** 3
#: Longest piece of file content quoted in an error message [characters].
_QUOTE = 40


def _quote(text: str) -> str:
    """``repr`` of file content, cut to a readable length for a one-line message."""
    return repr(text if len(text) <= _QUOTE else text[:_QUOTE] + "...")


def _read_text(path: Path, where: str) -> str:
    """The file's text, or a one-line error naming the encoding or size problem."""
    if not path.exists():
        raise InputDataError(f"{where} does not exist")
    if path.is_dir():
        raise InputDataError(f"{where} is a directory, not a file")
    if not path.is_file():
        raise InputDataError(f"{where} is not a regular file (a device or a pipe?); save the "
                             "record to a file first")
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise InputDataError(f"{where} is {size / 1e9:.1f} GB, more than the "
                             f"{MAX_BYTES / 1e9:.1f} GB a CSV record may have; split it")
    with open(path, "rb") as fh:
        raw = fh.read(MAX_BYTES + 1)
    if raw.startswith(b"\x89HDF\r\n\x1a\n"):
        raise InputDataError(f"{where} is an HDF5 file (a dataset?), not CSV: write one of "
                             "its records as CSV with damperwatch dataset export")
    if raw.startswith(b"PK\x03\x04"):
        raise InputDataError(f"{where} is a zip archive (a model file?), not CSV")
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")) or (len(raw) > 1 and b"\x00" in raw[:2]
                                                      and b"\x00\x00" not in raw[:4]):
        raise InputDataError(f"{where} is UTF-16 text; save it as UTF-8 (plain CSV) first")
    if b"\x00" in raw:
        raise InputDataError(f"{where} holds NUL bytes: a binary file, not CSV text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputDataError(
            f"{where} is not UTF-8 text (byte {exc.start}: {raw[exc.start:exc.start + 1]!r}; "
            "Latin-1 or Windows-1252?); save it as UTF-8 first") from None


def _check_delimiter(header: str, header_line: int, where: str) -> None:
    """Refuse a header separated by something other than commas, naming the fix."""
    if "," in header:
        return
    for sep, what, code in ((";", "semicolons", "sep=';', decimal=','"),
                            ("\t", "tabs", "sep='\\t'"), ("|", "'|'", "sep='|'")):
        if sep in header:
            raise InputDataError(
                f"{where} separates its columns with {what} (line {header_line}); "
                "damperwatch reads comma-separated files with '.' as the decimal point, "
                f"e.g. convert with pandas.read_csv(path, {code})"
                ".to_csv(new_path, index=False)")


def _parse_header(lines, columns, required, fs, where):
    """Column names and their targets from the header line.

    Returns
    -------
    names : list of str
        The file's column names.
    mapped : list of str or None
        Each column's target (``time_s``, a point, or None: ignored).
    points : list of str
        The points present, in file order.
    """
    header_line, header = lines[0]
    _check_delimiter(header, header_line, where)
    names = [h.strip().strip('"').strip() for h in header.split(",")]
    if all(_is_number(n) for n in names):
        raise InputDataError(
            f"{where} has no header: line {header_line} holds numbers; the first line must "
            f"name the columns, e.g. {TIME_COLUMN},B,B11,B12,B21,B22")
    if any(not n for n in names):
        raise InputDataError(f"{where} has an empty column name in its header {_quote(header)}")
    not_found = sorted(set(columns) - set(names))
    if not_found:
        raise InputDataError(
            f"{where}: column(s) {not_found} given in columns= are not in its header {names}")
    mapped = [columns.get(n, n) for n in names]
    targets = (TIME_COLUMN, SPEED_COLUMN, *_POINTS)
    unknown = [n for n, m in zip(names, mapped) if m is not None and m not in targets]
    if unknown:
        first = unknown[0][:_QUOTE]
        raise InputDataError(
            f"{where} has unknown column(s) {[u[:_QUOTE] for u in unknown[:6]]}; expected "
            f"{TIME_COLUMN}, {SPEED_COLUMN} and any of {', '.join(_POINTS)}: map other names "
            f"with columns={{'{first}': 'B11'}} (CLI --columns {first}=B11) or ignore them "
            f"with columns={{'{first}': None}} (CLI --columns {first}=none)")
    kept = [m for m in mapped if m is not None]
    duplicates = sorted({m for m in kept if kept.count(m) > 1})
    if duplicates:
        raise InputDataError(f"{where} has more than one column for {duplicates}")
    points = [m for m in mapped if m in _POINTS]
    if not points:
        raise InputDataError(
            f"{where} has no acceleration column; expected any of {', '.join(_POINTS)}")
    missing = [r for r in required if r not in points]
    if missing:
        raise InputDataError(
            f"{where} lacks required column(s) {missing}; it has {points}")
    if TIME_COLUMN not in mapped and fs is None:
        raise InputDataError(
            f"{where} has no {TIME_COLUMN} column; give the sampling rate with fs= (CLI --fs) "
            "or name the time column with time_column= (CLI --time-column)")
    return names, mapped, points


#: First characters of a line that is data for sure (not blank, not a comment): such
#: lines skip the full test of :func:`_is_content` (most of the reading time otherwise).
_DATA_START = frozenset("0123456789+-.")


def _is_content(line: str) -> bool:
    """A line that is neither blank nor a ``#`` comment."""
    return line[:1] in _DATA_START or bool(line.strip() and not line.lstrip().startswith("#"))


class _Rows(Sequence):
    """``(line number, line)`` of the content lines of a text, made only when asked for.

    Reading a 2 km record (25 000 lines) built a tuple per line for the error
    messages that name a line; this keeps the lines and the indices of the
    content lines, and hands the lines to ``np.loadtxt`` as a list.

    Parameters
    ----------
    lines : list of str
        All lines of the text.
    index : list of int
        0-based indices of the content lines, ascending.
    """

    def __init__(self, lines: list[str], index: list[int]) -> None:
        self.lines, self.index = lines, index

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return _Rows(self.lines, self.index[k])
        i = self.index[k]
        return i + 1, self.lines[i]

    def texts(self) -> list[str]:
        """The lines themselves (a slice of ``lines`` when they are consecutive)."""
        if not self.index:
            return []
        first, last = self.index[0], self.index[-1]
        if last - first + 1 == len(self.index):
            return self.lines[first:last + 1]
        return [self.lines[i] for i in self.index]


def _parse_table(rows, names, mapped, where) -> np.ndarray:
    """The data rows as a float array, shape (n_samples, n_columns), finite where used."""
    if not rows:
        raise InputDataError(f"{where} has a header but no data rows")
    texts = rows.texts() if isinstance(rows, _Rows) else [line for _, line in rows]
    try:
        data = np.loadtxt(texts, delimiter=",", ndmin=2, dtype=float)
    except ValueError:
        raise InputDataError(f"{where}: {_first_bad_cell(rows, names)}") from None
    if data.shape[1] != len(names):
        raise InputDataError(f"{where}: {_first_bad_cell(rows, names)}")
    used = [j for j, m in enumerate(mapped) if m is not None]
    finite = np.isfinite(data[:, used])
    if not finite.all():
        r, c = np.argwhere(~finite)[0]
        raise InputDataError(
            f"{where}: line {rows[r][0]}, column {names[used[c]]!r} is "
            f"{float(data[r, used[c]])} (NaN or infinite); fill or cut the gap before reading")
    return data


def _check_time(data, rows, mapped, fs, speed_kmh, min_duration, analysis_start, where):
    """The sampling rate [Hz], from the time column or ``fs``, checked against the band.

    Raises on a non-increasing or uneven time column, a rate that disagrees
    with ``fs``, a rate too low for the analysed band, or a record too short.
    """
    n = data.shape[0]
    if TIME_COLUMN in mapped:
        t = data[:, mapped.index(TIME_COLUMN)]
        steps = np.diff(t)
        if (steps <= 0).any():
            k = int(np.flatnonzero(steps <= 0)[0])
            raise InputDataError(
                f"{where}: {TIME_COLUMN} is not increasing: line {rows[k + 1][0]} has "
                f"t = {t[k + 1]:.9g} s after t = {t[k]:.9g} s")
        if n >= 2:
            step = (t[-1] - t[0]) / (n - 1)
            deviation = np.max(np.abs(steps - step)) / step
            if deviation > _TIME_TOLERANCE:
                raise InputDataError(
                    f"{where}: {TIME_COLUMN} is unevenly spaced: steps from "
                    f"{steps.min():.6g} to {steps.max():.6g} s, more than "
                    f"{_TIME_TOLERANCE:.0%} from the mean step {step:.6g} s; resample the "
                    "record to a uniform rate first")
            fs_file = 1.0 / step
            if fs is not None and abs(fs_file - fs) > 1e-3 * fs:
                raise InputDataError(
                    f"{where}: {TIME_COLUMN} gives a sampling rate of {fs_file:.6g} Hz but "
                    f"fs = {fs:g} Hz was given; drop fs or fix the time column")
            fs = fs_file
    if fs is None:
        # A single row with a time column: no rate to infer; report it as too short.
        raise InputDataError(f"{where} has a single data row; a record needs at least "
                             f"{min_duration:g} s of samples")

    f_top = FRAME_BAND_HZ
    band = f"the frame modes up to {FRAME_BAND_HZ:g} Hz"
    if speed_kmh is not None and speed_kmh / 3.6 / _SHORTEST_WAVELENGTH > f_top:
        f_top = speed_kmh / 3.6 / _SHORTEST_WAVELENGTH
        band = (f"the track excitation up to {f_top:.1f} Hz (3 m wavelength at "
                f"{speed_kmh:g} km/h)")
    if fs < _SAMPLES_PER_PERIOD * f_top:
        raise SamplingRateError(
            f"{where} is sampled at {fs:.6g} Hz, too low for the band analysed ({band}); "
            f"record at {math.ceil(_SAMPLES_PER_PERIOD * f_top)} Hz or more")
    duration = n / fs
    if duration < min_duration:
        raise InputDataError(
            f"{where} lasts {duration:.3g} s ({n} samples at {fs:.6g} Hz); at least "
            f"{min_duration:g} s are needed for stable RMS statistics (min_duration=)")
    if analysis_start >= duration:
        raise InputDataError(
            f"analysis_start = {analysis_start:g} s is beyond the record's {duration:.3g} s")
    if duration - analysis_start < min_duration:
        raise InputDataError(
            f"{where}: only {duration - analysis_start:.3g} s remain after the "
            f"{analysis_start:g} s lead-in (analysis_start=, CLI --skip) of its "
            f"{duration:.3g} s; at least {min_duration:g} s are needed: skip less")
    return float(fs)


def _check_values(data, rows, names, mapped, points, units, remove_mean, where) -> np.ndarray:
    """Accelerations [m/s^2], shape (n_points, n_samples), after the magnitude checks.

    Raises on absurd magnitudes, a constant channel, or (unless
    ``remove_mean``) a static offset; with ``remove_mean`` the means are removed.
    """
    point_cols = [mapped.index(p) for p in points]
    acc = data[:, point_cols].T * _UNITS[units]
    unit = "g" if units == "g" else "m/s^2"
    scale = _UNITS[units]
    peaks = np.max(np.abs(acc), axis=1)
    if peaks.max() > MAX_ABS_ACCELERATION:
        c = int(np.argmax(peaks))
        r = int(np.argmax(np.abs(acc[c])))
        raise InputDataError(
            f"{where}: column {names[point_cols[c]]!r} reaches {acc[c, r] / scale:.4g} {unit} "
            f"at line {rows[r][0]}, beyond {MAX_ABS_ACCELERATION / scale:.4g} {unit} "
            f"(~{MAX_ABS_ACCELERATION / GRAVITY:.0f} g): not a bogie-frame acceleration; check "
            "the units and the sensor scaling")
    spread = np.std(acc, axis=1)
    if (spread == 0).any():
        c = int(np.flatnonzero(spread == 0)[0])
        raise InputDataError(
            f"{where}: column {names[point_cols[c]]!r} is constant "
            f"({acc[c, 0] / scale:.6g} {unit}): a dead or disconnected sensor")
    means = np.mean(acc, axis=1)
    if not remove_mean and (np.abs(means) > MAX_OFFSET).any():
        c = int(np.argmax(np.abs(means)))
        name, mean = names[point_cols[c]], means[c]
        if units != "g" and abs(abs(mean) - 1.0) < 0.1:
            hint = ("it looks like g with gravity included although m/s^2 was declared: "
                    "pass units='g' and remove_mean=True (CLI --units g --remove-mean)")
        elif abs(abs(mean) - GRAVITY) < 1.0:
            hint = "gravity is included: pass remove_mean=True (CLI --remove-mean)"
        else:
            hint = ("a static offset (sensor bias?) would dominate the RMS: pass "
                    "remove_mean=True (CLI --remove-mean) if the mean carries no information")
        raise InputDataError(
            f"{where}: column {name!r} has a mean of {mean / scale:.4g} {unit}; {hint}")
    if remove_mean:
        acc = acc - means[:, None]
    return acc


def read_csv(
    path: str | os.PathLike,
    fs: float | None = None,
    columns: Mapping[str, str | None] | None = None,
    units: str = "m/s2",
    speed_kmh: float | None = None,
    min_duration: float = MIN_DURATION,
    required: Sequence[str] | None = None,
    analysis_start: float | None = None,
    remove_mean: bool = False,
    time_column: str | None = None,
) -> Record:
    """Read a recorded-acceleration CSV file, validating it thoroughly.

    Parameters
    ----------
    path : path-like
        Comma-separated file with a header line (``time_s,B,B11,B12,B21,B22``
        or any subset; see the module docstring).
    fs : float, optional
        Sampling rate [Hz]; required without a ``time_s`` column, otherwise it
        must agree with the time column (within 0.1 %).
    columns : mapping of str to str or None, optional
        File column name -> ``"time_s"`` or a point name, or None to ignore it,
        e.g. ``{"t": "time_s", "acc_front_left": "B11", "temp": None}``.
    units : {"m/s2", "g"}
        Unit of the acceleration columns; ``"g"`` values are multiplied by 9.80665.
    speed_kmh : float, optional
        Running speed [km/h] for a file that states none: a ``speed_kmh``
        column (the logged speed per sample, ``Record.speed_trace``) or else a
        ``# speed_kmh:`` metadata line takes precedence.
    min_duration : float
        Shortest accepted record [s] (default 15 s), after the lead-in.
    required : sequence of str, optional
        Points that must be present, e.g. ``("B11", "B22")``.
    analysis_start : float, optional
        Lead-in [s] to exclude from statistics; default the file's
        ``# analysis_start_s:`` line, else 0 (a measured record).
    remove_mean : bool
        Subtract each channel's mean (gravity, sensor bias) instead of
        rejecting a channel whose mean exceeds 0.5 m/s^2.
    time_column : str, optional
        Name of the file's time column [s] (the same as ``columns={name: "time_s"}``).

    Returns
    -------
    Record
        Accelerations [m/s^2], shape (n_points, n_samples), in file column order.
        ``metadata["header"]`` holds the ``# key: value`` lines and
        ``metadata["speed_source"]`` says where the speed came from
        (``"column"``, ``"header"``, ``"argument"`` or None).

    Raises
    ------
    InputDataError
        Missing, empty, non-UTF-8 or oversized file, no header, wrong delimiter,
        unknown, duplicate or missing columns, non-numeric, NaN or infinite
        values, non-increasing or unevenly spaced time, a record too short
        (after the lead-in), absurd magnitudes, an offset, a constant channel.
    SamplingRateError
        A sampling rate too low for the band analysed.
    """
    columns, required = _check_arguments(fs, columns, units, speed_kmh, min_duration, required,
                                         analysis_start, time_column)
    path = Path(path)
    where = f"CSV file {str(path)!r}"
    text = _read_text(path, where)
    all_lines = text.splitlines()
    lines = _Rows(all_lines, [i for i, line in enumerate(all_lines) if _is_content(line)])
    if not lines:
        raise InputDataError(f"{where} is empty; expected a header line such as "
                             f"{TIME_COLUMN},B,B11,B12,B21,B22 and one row per sample")
    header = parse_metadata([(n, line) for n, line in enumerate(all_lines[:lines[0][0] - 1],
                                                                start=1)
                             if line.lstrip().startswith("#")], where)
    names, mapped, points = _parse_header(lines, columns, required, fs, where)
    rows = lines[1:]
    data = _parse_table(rows, names, mapped, where)
    trace, speed_kmh, source = _speed(data, rows, names, mapped, header, speed_kmh, where)
    if analysis_start is None:
        analysis_start = float(header.get("analysis_start_s", 0.0))
    top = None if speed_kmh is None else (speed_kmh if trace is None else float(trace.max()))
    fs = _check_time(data, rows, mapped, fs, top, min_duration, analysis_start, where)
    acc = _check_values(data, rows, names, mapped, points, units, remove_mean, where)
    unit = "g" if units == "g" else "m/s^2"
    meta = {"source": str(path), "units_in_file": unit, "columns": dict(columns),
            "mean_removed": bool(remove_mean), "header": header, "speed_source": source}
    for key in ("vehicle_id", "start_time"):
        if key in header:
            meta[key] = header[key]
    return Record(acc, fs, tuple(points), None if trace is not None else speed_kmh,
                  float(analysis_start), meta, trace)


def _speed(data, rows, names, mapped, header, speed_kmh, where):
    """The speed: ``(trace or None, constant speed or None, where it came from)``.

    A ``speed_kmh`` column wins over a ``# speed_kmh:`` line, which wins over
    the argument: the file knows its own speed.
    """
    if SPEED_COLUMN in mapped:
        j = mapped.index(SPEED_COLUMN)
        trace = data[:, j]
        bad = np.flatnonzero(~(trace > 0))
        if bad.size:
            raise InputDataError(
                f"{where}: line {rows[bad[0]][0]}, speed column {names[j]!r} is "
                f"{trace[bad[0]]:g} km/h; the logged speed must be > 0 (cut standstills "
                "out of the record)")
        if trace.max() > 500:
            raise InputDataError(f"{where}: speed column {names[j]!r} reaches "
                                 f"{trace.max():g} km/h; give it in km/h")
        return trace.copy(), None, "column"
    if "speed_kmh" in header:
        return None, float(header["speed_kmh"]), "header"
    if speed_kmh is not None:
        return None, float(speed_kmh), "argument"
    return None, None, None


def export_csv(dataset_path: str | os.PathLike, index: int, out_path: str | os.PathLike,
               overwrite: bool = False) -> Record:
    """Write record ``index`` of a dataset file to CSV (see :func:`write_csv`).

    Parameters
    ----------
    dataset_path : path-like
        HDF5 dataset file.
    index : int
        Record index.
    out_path : path-like
        CSV file to write (atomically).
    overwrite : bool
        Replace an existing CSV file (default False).

    Returns
    -------
    Record
        The record written.  Its speed, lead-in and failed damper are in the
        file's ``# key: value`` lines, which :func:`read_csv` reads back.
    """
    from damperwatch.atomic import check_writable
    from damperwatch.datasets.store import open_dataset

    check_writable(out_path, overwrite, inputs=[dataset_path])
    with open_dataset(dataset_path, allow_incomplete=True) as ds:
        record = ds.record(index)
    labels = record.metadata.get("labels", {})
    extra = {"failed": labels.get("failed", "")}
    extra = {k: v for k, v in extra.items() if v != ""}
    extra["source"] = f"{Path(dataset_path).name} record {int(index)}"
    write_csv(record, out_path, overwrite=overwrite, metadata=extra)
    return record
