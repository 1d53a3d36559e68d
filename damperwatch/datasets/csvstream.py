"""Long CSV records read window by window, in bounded memory.

:func:`iter_windows` reads a file in the format of :mod:`~damperwatch.datasets.csvio`
a block of rows at a time and yields consecutive windows of a given distance
[m] as :class:`~damperwatch.records.Record` objects, so that an hour at 1 kHz
(3.6 million rows) never sits in memory at once: at most two windows and one
block do.  Each window is checked as :func:`~damperwatch.datasets.csvio.read_csv`
checks a file (finite values, uniform time, magnitudes, offsets), with line
numbers of the file.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from damperwatch.datasets import csvio
from damperwatch.exceptions import InputDataError
from damperwatch.records import Record

__all__ = ["BLOCK_ROWS", "Window", "iter_windows"]

#: Rows parsed per block.
BLOCK_ROWS = 50_000


@dataclass(frozen=True)
class Window:
    """One window of a long record.

    Attributes
    ----------
    record : Record
        The window's accelerations [m/s^2], time restarting at 0.
    index : int
        Window number from 0.
    start_s, end_s : float
        Time of its first sample and just after its last [s], from the file's start.
    start_m, end_m : float
        Distance run at those instants [m].
    """

    record: Record
    index: int
    start_s: float
    end_s: float
    start_m: float
    end_m: float


class _Rows(Sequence):
    """Line numbers of consecutive rows, for messages: ``rows[i][0]``."""

    def __init__(self, first_line: int, count: int) -> None:
        self.first, self.count = first_line, count

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, i):
        return (self.first + int(i), "")


def _blocks(fh, first_line: int, names: Sequence[str], where: str):
    """Consecutive parsed blocks ``(line number of the first row, array (rows, columns))``."""
    line = first_line
    while True:
        lines = []
        for text in fh:
            lines.append(text)
            if len(lines) == BLOCK_ROWS:
                break
        rows = [t for t in lines if t.strip() and not t.lstrip().startswith("#")]
        if not rows:
            return
        numbered = list(enumerate(rows, start=line))
        try:
            data = np.loadtxt(rows, delimiter=",", ndmin=2, dtype=float)
        except ValueError:
            raise InputDataError(f"{where}: {csvio._first_bad_cell(numbered, names)}") from None
        if data.shape[1] != len(names):
            raise InputDataError(f"{where}: {csvio._first_bad_cell(numbered, names)}")
        yield line, data
        line += len(lines)


def _open(path: Path, where: str):
    if not path.exists():
        raise InputDataError(f"{where} does not exist")
    if not path.is_file():
        raise InputDataError(f"{where} is not a regular file")
    return open(path, encoding="utf-8-sig")


def iter_windows(path: str | os.PathLike, window_m: float, fs: float | None = None,
                 columns: Mapping[str, str | None] | None = None, units: str = "m/s2",
                 speed_kmh: float | None = None, required: Sequence[str] | None = None,
                 analysis_start: float | None = None, remove_mean: bool = False,
                 time_column: str | None = None) -> Iterator[Window]:
    """Consecutive windows of ``window_m`` metres of a CSV record, read in blocks.

    The options are those of :func:`~damperwatch.datasets.csvio.read_csv`.  The
    distance is the integral of the logged ``speed_kmh`` column, or the constant
    speed times the time.  A last window shorter than half ``window_m`` joins
    the one before.  The lead-in (``analysis_start``) is left out of the
    statistics of the window(s) it falls in.  ``remove_mean`` removes each
    window's own mean.

    Parameters
    ----------
    path : path-like
        CSV file.
    window_m : float
        Window length [m], > 0.
    fs, columns, units, speed_kmh, required, analysis_start, remove_mean, time_column
        As for :func:`~damperwatch.datasets.csvio.read_csv`.

    Yields
    ------
    Window

    Raises
    ------
    InputDataError
        As :func:`~damperwatch.datasets.csvio.read_csv` does, for the header
        and for each block; a file without any speed.
    """
    if isinstance(window_m, bool) or not (isinstance(window_m, (int, float))
                                          and math.isfinite(window_m) and window_m > 0):
        raise InputDataError(f"window length must be > 0 m, got {window_m!r}")
    columns, required = csvio._check_arguments(fs, columns, units, speed_kmh, 0.0, required,
                                               analysis_start, time_column)
    path = Path(path)
    where = f"CSV file {str(path)!r}"
    try:
        with _open(path, where) as fh:
            comments, lineno, header_text = [], 0, None
            for text in fh:
                lineno += 1
                if not text.strip():
                    continue
                if text.lstrip().startswith("#"):
                    comments.append((lineno, text.rstrip("\n")))
                    continue
                header_text = text.rstrip("\n")
                break
            if header_text is None:
                raise InputDataError(f"{where} is empty; expected a header line such as "
                                     f"{csvio.TIME_COLUMN},B,B11,B12,B21,B22 and rows")
            header = csvio.parse_metadata(comments, where)
            names, mapped, points = csvio._parse_header([(lineno, header_text)], columns,
                                                        required, fs, where)
            lead = float(header.get("analysis_start_s", 0.0)) if analysis_start is None \
                else float(analysis_start)
            reader = _Reader(names, mapped, points, header, fs, units, speed_kmh, lead,
                             remove_mean, float(window_m), where, str(path))
            yield from reader.windows(_blocks(fh, lineno + 1, names, where))
    except UnicodeDecodeError:
        raise InputDataError(f"{where} is not UTF-8 text; save it as UTF-8 first") from None


class _Reader:
    """Cuts parsed blocks into windows by distance; two windows in memory at most."""

    def __init__(self, names, mapped, points, header, fs, units, speed_kmh, lead,
                 remove_mean, window_m, where, source) -> None:
        self.names, self.mapped, self.points, self.header = names, mapped, points, header
        self.fs, self.units, self.speed_kmh, self.lead = fs, units, speed_kmh, lead
        self.remove_mean, self.window_m, self.where, self.source = (
            remove_mean, window_m, where, source)
        self.step = None if fs is None else 1.0 / fs
        self.t_last = None
        self.n_done, self.dist_done, self.index = 0, 0.0, 0

    def _check_block(self, line: int, data: np.ndarray) -> None:
        used = [j for j, m in enumerate(self.mapped) if m is not None]
        finite = np.isfinite(data[:, used])
        if not finite.all():
            r, c = np.argwhere(~finite)[0]
            raise InputDataError(
                f"{self.where}: line {line + r}, column {self.names[used[c]]!r} is "
                f"{float(data[r, used[c]])} (NaN or infinite); fill or cut the gap first")
        if csvio.TIME_COLUMN not in self.mapped:
            return
        t = data[:, self.mapped.index(csvio.TIME_COLUMN)]
        joined = t if self.t_last is None else np.concatenate([[self.t_last], t])
        steps = np.diff(joined)
        self.t_last = float(t[-1])
        if not steps.size:
            return
        if self.step is None or (self.n_done == 0 and self.fs is None):
            self.step = float((joined[-1] - joined[0]) / steps.size)
        bad = np.flatnonzero((steps <= 0)
                             | (np.abs(steps - self.step) > csvio._TIME_TOLERANCE * self.step))
        if bad.size:
            k = int(bad[0])
            raise InputDataError(
                f"{self.where}: {csvio.TIME_COLUMN} is not uniform at line "
                f"{line + k - (self.t_last is not None and joined.size > t.size)}: step "
                f"{steps[k]:.6g} s against {self.step:.6g} s; resample to a uniform rate first")

    def _speeds(self, data: np.ndarray) -> np.ndarray:
        """Speed [m/s] of each row."""
        if csvio.SPEED_COLUMN in self.mapped:
            return np.clip(data[:, self.mapped.index(csvio.SPEED_COLUMN)], 0, None) / 3.6
        const = self.header.get("speed_kmh", self.speed_kmh)
        if const is None:
            raise InputDataError(f"{self.where} has no speed: give a speed (CLI --speed KMH), "
                                 "or log it in a speed_kmh column")
        return np.full(data.shape[0], float(const) / 3.6)

    def _emit(self, first_line: int, data: np.ndarray) -> Window:
        rows = _Rows(first_line, data.shape[0])
        trace, v, source = csvio._speed(data, rows, self.names, self.mapped, self.header,
                                        self.speed_kmh, self.where)
        fs = 1.0 / self.step
        n = data.shape[0]
        start_s = self.n_done * self.step
        lead = min(max(0.0, self.lead - start_s), n * self.step)
        csvio._check_time(data, rows, self.mapped, fs, v if trace is None else trace.max(),
                          0.0, 0.0, self.where)
        acc = csvio._check_values(data, rows, self.names, self.mapped, self.points,
                                  self.units, self.remove_mean, self.where)
        meta = {"source": self.source, "header": self.header, "window": self.index,
                "speed_source": source}
        rec = Record(acc, fs, tuple(self.points), v, lead, meta, trace)
        length = float(np.sum(self._speeds(data)) * self.step)
        win = Window(rec, self.index, start_s, (self.n_done + n) * self.step, self.dist_done,
                     self.dist_done + length)
        self.n_done += n
        self.dist_done += length
        self.index += 1
        return win

    def windows(self, blocks) -> Iterator[Window]:
        pending: list[tuple[int, np.ndarray]] = []
        done: tuple[int, np.ndarray] | None = None  # the last full window, not yet emitted
        for line, data in blocks:
            self._check_block(line, data)
            pending.append((line, data))
            if self.step is None:
                continue
            while pending:
                first, buffer = pending[0][0], np.vstack([b for _, b in pending])
                dist = np.cumsum(self._speeds(buffer)) * self.step
                cut = int(np.searchsorted(dist, self.window_m)) + 1
                if cut > buffer.shape[0]:
                    pending = [(first, buffer)]
                    break
                if done is not None:
                    yield self._emit(*done)
                done = (first, buffer[:cut])
                pending = [(first + cut, buffer[cut:])] if cut < buffer.shape[0] else []
        if self.step is None:
            raise InputDataError(f"{self.where} has fewer than two rows; give fs= (CLI --fs)")
        tail = (pending[0][0], np.vstack([b for _, b in pending])) if pending else None
        if tail is not None and done is not None and \
                np.sum(self._speeds(tail[1])) * self.step < 0.5 * self.window_m:
            done = (done[0], np.vstack([done[1], tail[1]]))  # a short tail joins its neighbour
            tail = None
        if done is None and tail is None:
            raise InputDataError(f"{self.where} has a header but no data rows")
        for part in (done, tail):
            if part is not None:
                yield self._emit(*part)
