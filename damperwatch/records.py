"""The acceleration record: the one data convention shared by every part.

A record holds vertical accelerations [m/s^2] at some of the reference points,
as an array of shape ``(n_channels, n_samples)``: **channels first, time last**,
sampled uniformly at ``fs`` [Hz] from t = 0 s.  ``analysis_start`` [s] marks the
end of the lead-in (track smoothing and transient) that statistics leave out.
A record at varying speed carries ``speed_trace`` [km/h], shape ``(n_samples,)``;
its ``speed_kmh`` is then the mean over the analysis window, which detectors that
assume a constant speed use.  See ``docs/conventions.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from damperwatch.exceptions import InputDataError

__all__ = ["Record"]


@dataclass(frozen=True)
class Record:
    """Accelerations at reference points, with what produced them.

    Parameters
    ----------
    accelerations : ndarray, shape (n_channels, n_samples)
        Vertical acceleration [m/s^2].
    fs : float
        Sampling rate [Hz].
    channels : tuple of str
        Point names, a subset of ``("B", "B11", "B12", "B21", "B22")``.
    speed_kmh : float or None
        Running speed [km/h] if known.
    analysis_start : float
        Time [s] before which samples are lead-in and excluded from statistics.
    metadata : dict
        What produced the record (damper state, track settings, seed ...).
    speed_trace : ndarray, shape (n_samples,), or None
        Running speed [km/h] at each sample when it varies within the record
        (a logged speed); None for a constant speed.  When given without
        ``speed_kmh``, ``speed_kmh`` becomes its mean over the analysis window.
    """

    accelerations: np.ndarray
    fs: float
    channels: tuple[str, ...]
    speed_kmh: float | None = None
    analysis_start: float = 0.0
    metadata: dict = field(default_factory=dict)
    speed_trace: np.ndarray | None = None

    def __post_init__(self) -> None:
        acc = np.asarray(self.accelerations)
        if acc.ndim != 2:
            raise InputDataError(
                f"accelerations must have shape (n_channels, n_samples), got shape {acc.shape}"
            )
        if acc.shape[0] != len(self.channels):
            raise InputDataError(
                f"accelerations have {acc.shape[0]} channels but {len(self.channels)} "
                f"channel names were given ({list(self.channels)})"
            )
        if len(set(self.channels)) != len(self.channels):
            raise InputDataError(f"duplicate channel names in {list(self.channels)}")
        if not (math.isfinite(self.fs) and self.fs > 0):
            raise InputDataError(f"sampling rate fs must be > 0 Hz, got {self.fs!r}")
        object.__setattr__(self, "channels", tuple(self.channels))
        if self.speed_trace is not None:
            trace = np.asarray(self.speed_trace, dtype=float)
            if trace.shape != (acc.shape[1],):
                raise InputDataError(f"speed_trace must have shape ({acc.shape[1]},) (one speed "
                                     f"per sample), got shape {trace.shape}")
            if not (np.all(np.isfinite(trace)) and np.all(trace > 0)):
                raise InputDataError("speed_trace must hold running speeds > 0 km/h, finite; "
                                     f"its lowest is {np.nanmin(trace):g} km/h")
            object.__setattr__(self, "speed_trace", trace)
            if self.speed_kmh is None:
                start = min(self._first_analysed(), trace.size - 1)
                object.__setattr__(self, "speed_kmh", float(np.mean(trace[start:])))

    def _first_analysed(self) -> int:
        return math.ceil(self.analysis_start * self.fs - 1e-9)

    @property
    def n_samples(self) -> int:
        """Number of samples per channel."""
        return self.accelerations.shape[1]

    @property
    def time(self) -> np.ndarray:
        """Sample instants [s], shape (n_samples,)."""
        return np.arange(self.n_samples) / self.fs

    @property
    def duration(self) -> float:
        """Record duration ``n_samples / fs`` [s]."""
        return self.n_samples / self.fs

    def analysed(self) -> np.ndarray:
        """Accelerations after the lead-in, shape (n_channels, n_analysed) [m/s^2]."""
        return self.accelerations[:, self._first_analysed():]

    def channel(self, name: str) -> np.ndarray:
        """One channel's whole time history [m/s^2], shape (n_samples,)."""
        if name not in self.channels:
            raise InputDataError(
                f"record has no point {name!r}; it has {list(self.channels)}"
            )
        return self.accelerations[self.channels.index(name)]

    def rms(self) -> dict[str, float]:
        """RMS acceleration [m/s^2] per channel after the lead-in."""
        a = self.analysed()
        return dict(zip(self.channels, np.sqrt(np.mean(a**2, axis=1)).tolist()))

    def peak(self) -> dict[str, float]:
        """Largest absolute acceleration [m/s^2] per channel after the lead-in."""
        return dict(zip(self.channels, np.max(np.abs(self.analysed()), axis=1).tolist()))

    def select(self, channels: list[str] | tuple[str, ...]) -> Record:
        """A record with only the named channels, in that order."""
        rows = [self.channel(c) for c in channels]
        return Record(np.vstack(rows), self.fs, tuple(channels), self.speed_kmh,
                      self.analysis_start, dict(self.metadata), self.speed_trace)

    @property
    def distance(self) -> np.ndarray:
        """Distance run [m] at each sample from the first, shape (n_samples,).

        The integral of ``speed_trace`` (trapezoidal rule), or ``speed_kmh t``.

        Raises
        ------
        InputDataError
            If the record has no speed.
        """
        if self.speed_trace is not None:
            v = self.speed_trace / 3.6
            steps = 0.5 * (v[1:] + v[:-1]) / self.fs
            return np.concatenate([[0.0], np.cumsum(steps)])
        if self.speed_kmh is None:
            raise InputDataError("record has no speed, so no distance; give the running speed")
        return self.time * (self.speed_kmh / 3.6)

    def window(self, start: int, stop: int) -> Record:
        """The samples ``start:stop`` as a record of their own, the lead-in dropped.

        Parameters
        ----------
        start, stop : int
            Sample indices, ``0 <= start < stop <= n_samples``.

        Returns
        -------
        Record
            Time restarts at 0; ``analysis_start`` is what remains of the lead-in
            (0 for a window after it); ``speed_kmh`` is the window's own mean
            speed when the record has a ``speed_trace``.
        """
        if not (isinstance(start, (int, np.integer)) and isinstance(stop, (int, np.integer))
                and 0 <= start < stop <= self.n_samples):
            raise InputDataError(f"window {start}:{stop} is outside the record's "
                                 f"{self.n_samples} samples")
        lead = max(0.0, self.analysis_start - start / self.fs)
        trace = None if self.speed_trace is None else self.speed_trace[start:stop]
        meta = {**self.metadata, "window_samples": [int(start), int(stop)]}
        return Record(self.accelerations[:, start:stop], self.fs, self.channels,
                      None if trace is not None else self.speed_kmh, lead, meta, trace)

    @classmethod
    def from_dataframe(cls, df, fs: float | None = None, speed_kmh: float | None = None,
                       analysis_start: float = 0.0, metadata: dict | None = None) -> Record:
        """A record from a pandas DataFrame with one column per point.

        Parameters
        ----------
        df : pandas.DataFrame
            Columns among ``B, B11, B12, B21, B22`` [m/s^2]; optionally a
            ``time_s`` column (or a float index named ``time_s``) [s] and a
            ``speed_kmh`` column (the logged speed per sample [km/h]).  Other
            columns are an error: select or rename them first.
        fs : float, optional
            Sampling rate [Hz]; required without ``time_s``, otherwise checked
            against it (0.1 %).
        speed_kmh : float, optional
            Constant running speed [km/h], for a frame without ``speed_kmh``.
        analysis_start : float
            Lead-in [s] left out of statistics (0 for a measured record).
        metadata : dict, optional
            Stored on the record.

        Returns
        -------
        Record

        Raises
        ------
        InputDataError
            Unknown columns, no acceleration column, uneven or missing time, a
            speed given both ways, non-numeric or non-finite values.
        ImportError
            If pandas is not installed (``pip install 'damperwatch[pandas]'``).
        """
        from damperwatch.simulators.dofs import POINTS

        pd = _pandas()
        if not isinstance(df, pd.DataFrame):
            raise InputDataError(f"from_dataframe needs a pandas DataFrame, got a "
                                 f"{type(df).__name__}")
        frame = df.reset_index() if df.index.name == "time_s" else df
        names = [str(c) for c in frame.columns]
        unknown = [n for n in names if n not in (*POINTS, "time_s", "speed_kmh")]
        if unknown:
            raise InputDataError(
                f"DataFrame column(s) {unknown} are not points ({', '.join(POINTS)}), time_s "
                f"or speed_kmh; rename them (df.rename(columns={{{unknown[0]!r}: 'B11'}})) "
                "or drop them")
        points = [n for n in names if n in POINTS]
        if not points:
            raise InputDataError(f"DataFrame has no acceleration column ({', '.join(POINTS)})")
        try:
            acc = frame[points].to_numpy(dtype=float).T
        except (TypeError, ValueError):
            raise InputDataError("DataFrame acceleration columns must be numeric") from None
        if not np.all(np.isfinite(acc)):
            raise InputDataError("DataFrame accelerations contain NaN or infinite values")
        if "time_s" in names:
            t = frame["time_s"].to_numpy(dtype=float)
            if t.size < 2 or np.any(np.diff(t) <= 0):
                raise InputDataError("DataFrame time_s must increase, with at least 2 rows")
            step = (t[-1] - t[0]) / (t.size - 1)
            if np.max(np.abs(np.diff(t) - step)) > 0.01 * step:
                raise InputDataError("DataFrame time_s is unevenly spaced; resample first")
            if fs is not None and abs(1.0 / step - fs) > 1e-3 * fs:
                raise InputDataError(f"time_s gives {1.0 / step:.6g} Hz but fs = {fs:g} Hz")
            fs = 1.0 / step
        if fs is None:
            raise InputDataError("DataFrame has no time_s column or index; give fs=")
        trace = None
        if "speed_kmh" in names:
            if speed_kmh is not None:
                raise InputDataError("the DataFrame has a speed_kmh column; do not give "
                                     "speed_kmh= too")
            trace = frame["speed_kmh"].to_numpy(dtype=float)
        return cls(acc, float(fs), tuple(points), speed_kmh, float(analysis_start),
                   dict(metadata or {}), trace)

    def to_dataframe(self):
        """The record as a pandas DataFrame indexed by ``time_s`` [s].

        Returns
        -------
        pandas.DataFrame
            One column per channel [m/s^2], plus ``speed_kmh`` [km/h] when the
            record has a ``speed_trace``; :meth:`from_dataframe` reads it back.

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install 'damperwatch[pandas]'``).
        """
        pd = _pandas()
        data = dict(zip(self.channels, self.accelerations))
        if self.speed_trace is not None:
            data["speed_kmh"] = self.speed_trace
        return pd.DataFrame(data, index=pd.Index(self.time, name="time_s"))


def _pandas():
    try:
        import pandas
    except ImportError:
        raise ImportError("Record.from_dataframe and Record.to_dataframe need pandas: "
                          "pip install 'damperwatch[pandas]'") from None
    return pandas
