"""Exceptions raised by damperwatch.

Every user-facing error subclasses :class:`DamperwatchError`, so the command
line can print one clear line for it instead of a traceback.  Errors about
values also subclass :class:`ValueError` so that generic callers can catch them
the usual way.
"""

from __future__ import annotations

__all__ = [
    "DamperwatchError",
    "InputDataError",
    "ModelFileError",
    "ParameterError",
    "SamplingRateError",
]


class DamperwatchError(Exception):
    """Base class of every error damperwatch raises on purpose."""


class ParameterError(DamperwatchError, ValueError):
    """A model, track or simulation parameter is out of its valid range."""


class SamplingRateError(ParameterError):
    """A sampling rate is too low for the excitation band or the analysis."""


class InputDataError(DamperwatchError, ValueError):
    """A recorded-acceleration file or array is malformed."""


class ModelFileError(DamperwatchError, ValueError):
    """A saved detector file is missing, foreign or holds untrusted types."""
