"""The acceleration record: the one data convention shared by every part.

A record holds vertical accelerations [m/s^2] at some of the reference points,
as an array of shape ``(n_channels, n_samples)``: **channels first, time last**,
sampled uniformly at ``fs`` [Hz] from t = 0 s.  ``analysis_start`` [s] marks the
end of the lead-in (track smoothing and transient) that statistics leave out.
See ``docs/conventions.md``.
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
    """

    accelerations: np.ndarray
    fs: float
    channels: tuple[str, ...]
    speed_kmh: float | None = None
    analysis_start: float = 0.0
    metadata: dict = field(default_factory=dict)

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
        return self.accelerations[:, math.ceil(self.analysis_start * self.fs - 1e-9):]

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
                      self.analysis_start, dict(self.metadata))
