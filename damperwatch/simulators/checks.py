"""Checks at the entry of a simulation: argument types and the size of the record.

A wrong type (a dict where a :class:`DamperState` is expected, a quality name
where a :class:`TrackSettings` is) or a record too big for memory is refused
before any work, in one line that names the problem and the fix.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from damperwatch.exceptions import ParameterError

__all__ = ["BYTES_PER_SAMPLE", "MAX_SAMPLES", "check_record_size", "check_speed",
           "coerce_simulation_inputs", "record_samples"]

#: Largest record simulated in one piece [samples per channel]: 20 million, i.e.
#: 11 hours at 500 Hz; the five float64 channels then take 0.8 GB and the
#: simulation's work arrays about four times that.
MAX_SAMPLES = 20_000_000
#: Memory per sample and channel during a simulation [bytes], for the estimate
#: quoted in the message (float64 output plus the wheel inputs and their rates).
BYTES_PER_SAMPLE = 8 * (5 + 8) // 5


def check_speed(speed_kmh: float) -> None:
    """Raise ParameterError unless ``speed_kmh`` is a number in (0, 500] km/h.

    Parameters
    ----------
    speed_kmh : float
        Running speed [km/h]; a bool is refused (``simulate(True)`` is a slip).
    """
    if isinstance(speed_kmh, bool) or not isinstance(speed_kmh, (int, float)) or \
            not math.isfinite(speed_kmh) or not 0 < speed_kmh <= 500:
        raise ParameterError(f"speed must be a number in (0, 500] km/h, got {speed_kmh!r}")


def record_samples(length: float, speed_kmh: float, fs: float) -> int:
    """Samples per channel of a run over ``length`` m at ``speed_kmh`` sampled at ``fs``.

    Parameters
    ----------
    length : float
        Track length [m].
    speed_kmh : float
        Running speed [km/h].
    fs : float
        Sampling rate [Hz].
    """
    return round(length / (speed_kmh / 3.6) * fs) + 1


def check_record_size(length: float, speed_kmh: float, fs: float) -> int:
    """The record's samples per channel; ParameterError if above :data:`MAX_SAMPLES`.

    Parameters
    ----------
    length : float
        Track length [m].
    speed_kmh : float
        Running speed [km/h].
    fs : float
        Sampling rate [Hz].
    """
    n = record_samples(length, speed_kmh, fs)
    if n > MAX_SAMPLES:
        duration = length / (speed_kmh / 3.6)
        raise ParameterError(
            f"a run over {length:g} m at {speed_kmh:g} km/h sampled at {fs:g} Hz lasts "
            f"{duration:.4g} s: {n:.3g} samples per channel (about "
            f"{n * BYTES_PER_SAMPLE * 5 / 1e9:.3g} GB), more than the {MAX_SAMPLES:.3g} "
            "simulated at once; shorten the track, raise the speed or lower the sampling rate")
    return n


def coerce_simulation_inputs(damper, params, track):
    """Check the types of :func:`~damperwatch.simulators.simulate.simulate`'s inputs.

    A plain mapping of corner fractions is accepted as a damper state
    (``{"21": 0.4}`` -> ``DamperState({"21": 0.4})``); any other wrong type is
    a ParameterError that names the type expected.

    Parameters
    ----------
    damper : DamperState, mapping of str to float, or None
        Damper state, or damping fractions per corner.
    params : BogieParameters or None
        Physical parameters.
    track : TrackSettings, TrackProfile or None
        Track settings or a synthesised profile.

    Returns
    -------
    tuple
        ``(damper, params, track)`` with ``damper`` a DamperState or None.
    """
    from damperwatch.simulators.parameters import BogieParameters, DamperState
    from damperwatch.simulators.track import TrackProfile, TrackSettings

    if isinstance(damper, Mapping):
        damper = DamperState(dict(damper))
    elif damper is not None and not isinstance(damper, DamperState):
        raise ParameterError(f"damper must be a DamperState or a mapping such as "
                             f"{{'21': 0.4}}, got {type(damper).__name__} {damper!r}")
    if params is not None and not isinstance(params, BogieParameters):
        raise ParameterError(f"params must be a BogieParameters, got {type(params).__name__}")
    if isinstance(track, str):
        raise ParameterError(f"track must be a TrackSettings or a TrackProfile, got the string "
                             f"{track!r}; for a quality index use "
                             f"TrackSettings.for_quality({track!r})")
    if track is not None and not isinstance(track, (TrackSettings, TrackProfile)):
        raise ParameterError(f"track must be a TrackSettings or a TrackProfile, got "
                             f"{type(track).__name__}")
    return damper, params, track
