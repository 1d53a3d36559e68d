"""The hard conditions: one definition of the field-like records every evaluation uses.

A real bogie is never the Table 1 bogie, a real track never the model's and a
logged speed never exact.  :func:`hard_conditions_spec` is the
:class:`~damperwatch.datasets.spec.DatasetSpec` of records that cover that
(issue 8, item 1), drawn per record and never told to the detectors:

* every Table 1 parameter off the detectors' model: masses, inertias,
  stiffnesses and damping constants each within +/-10 %, the wheelset roll
  inertia J_w (not in Table 1, estimated) within +/-30 %, the geometry
  (a_b, b, e, from drawings) within +/-1 %;
* the track under each wheel on k_r or 2 k_r (``track_factor`` 1 or 2, the two
  readings of the paper), and k_r, c_r within +/-10 % on top;
* every healthy damper and every spring within +/-5 % per corner;
* cross-level drawn in 0-1 mm, and exactly 0 (both rails alike) in a quarter
  of the records;
* Gaussian track synthesis, vertical sigma drawn in 1.0-2.2 mm, with as many
  spectral lines as the record's length needs for the track not to repeat
  within it (``n_components=None``; the paper's 300 lines repeat every 920 m,
  so a long record's statistics would stop averaging down as a real line's do);
* white sensor noise, 0.02 m/s^2 plus 2 % of each channel's RMS;
* speed drawn in 60-160 km/h; the speed handed to the detectors (the label and
  record ``speed_kmh``) off the true one (label ``true_speed_kmh``) by up to
  +/-3 %.

Sampling rate and record length are per file (one ``fs`` per HDF5 file), so
the 100-1000 Hz, 500 m-5 km span is a family of specs:
:func:`widened_specs` gives one spec per pair of :data:`WIDENED_FORMATS`.

:func:`calibration_conditions_spec` is the narrower set the model-based
defaults were first calibrated and evaluated on (cross-level always >= 0.2 mm,
four-parameter-family perturbation of 3 %, exact speed), kept so that the
results measured on it can be reproduced.
"""

from __future__ import annotations

from damperwatch.datasets.spec import PERTURBABLE, DatasetSpec, Range
from damperwatch.exceptions import ParameterError

__all__ = [
    "CALIBRATION_CONDITIONS",
    "HARD_CONDITIONS",
    "TARGET_SPEEDS",
    "WIDENED_FORMATS",
    "calibration_conditions_spec",
    "condition_specs",
    "hard_conditions_spec",
    "sub_seed",
    "widened_specs",
]

#: Speed range [km/h] of the hard conditions (and of the issue's targets).
TARGET_SPEEDS: tuple[float, float] = (60.0, 160.0)

#: The geometry of the bogie (from drawings): perturbed far less than the rest.
_GEOMETRY = ("a_b", "b", "e")

#: The hard conditions of issue 8, item 1, as ``DatasetSpec`` keywords.
HARD_CONDITIONS: dict = {
    "speeds": Range(*TARGET_SPEEDS),
    "sigma": Range(1.0e-3, 2.2e-3),
    "synthesis": ("gaussian",),
    "n_components": None,
    "cross_level": Range(0.0, 1.0e-3),
    "cross_level_zero_share": 0.25,
    "damper_tolerance": 0.05,
    "spring_tolerance": 0.05,
    "parameter_perturbation": 0.10,
    "perturbed": PERTURBABLE + _GEOMETRY,
    # J_w is estimated, not given (docs/model.md); a wheelbase is known to the millimetre.
    "perturbation_widths": {"J_w": 0.30, "a_b": 0.01, "b": 0.01, "e": 0.01},
    "track_factors": (1.0, 2.0),
    "noise_abs": 0.02,
    "noise_rel": 0.02,
    "speed_error": 0.03,
    "healthy_repeats": 5,
    "realisations": 8,
}

#: The narrower conditions of the first calibration (``docs/evaluation.md``'s
#: 3000-record set): cross-level 0.2-1.0 mm, 3 % perturbation, exact speed.
CALIBRATION_CONDITIONS: dict = {
    "speeds": Range(*TARGET_SPEEDS),
    "sigma": Range(1.0e-3, 2.0e-3),
    "synthesis": ("gaussian",),
    "cross_level": Range(0.2e-3, 1.0e-3),
    "damper_tolerance": 0.05,
    "spring_tolerance": 0.05,
    "parameter_perturbation": 0.03,
    "noise_abs": 0.02,
    "noise_rel": 0.02,
    "healthy_repeats": 5,
    "realisations": 8,
}

#: (sampling rate [Hz], record length [m]) pairs spanning 100-1000 Hz and 500 m-5 km.
WIDENED_FORMATS: tuple[tuple[float, float], ...] = (
    (100.0, 5000.0), (200.0, 500.0), (500.0, 2000.0), (1000.0, 1000.0))


def hard_conditions_spec(**changes) -> DatasetSpec:
    """A :class:`~damperwatch.datasets.spec.DatasetSpec` for the hard conditions.

    See the module docstring (and :data:`HARD_CONDITIONS`): every parameter
    off the model, both track readings, per-corner tolerances, cross-level
    from none to 1 mm, noise, a speed known to +/-3 %; 2 km at 500 Hz unless
    changed; the four dampers at the paper's levels 0.8-0 and the healthy bogie
    five times per realisation.

    Parameters
    ----------
    **changes
        ``DatasetSpec`` fields to override, e.g. ``realisations=40, seed=7``.

    Returns
    -------
    DatasetSpec
        ``25 * realisations`` records with the default states.
    """
    return DatasetSpec(**{**HARD_CONDITIONS, **changes})


def calibration_conditions_spec(**changes) -> DatasetSpec:
    """The narrower conditions the defaults were first calibrated on.

    :data:`CALIBRATION_CONDITIONS`, changed by ``changes``.

    Parameters
    ----------
    **changes
        ``DatasetSpec`` fields to override.

    Returns
    -------
    DatasetSpec
    """
    return DatasetSpec(**{**CALIBRATION_CONDITIONS, **changes})


def sub_seed(seed: int, part: int) -> int:
    """Seed of part ``part`` (0-15) of a set made of several specs with seed ``seed``.

    ``16 * seed + part``: distinct for every (seed, part), so two sets with
    different seeds never share a record's draws.

    Parameters
    ----------
    seed : int
        The set's seed, >= 0.
    part : int
        Index of the spec within the set, 0-15.
    """
    if not 0 <= part < 16:
        raise ParameterError(f"part must be in 0-15, got {part}")
    return 16 * int(seed) + part


def condition_specs(n_healthy: int, n_per_cell: int, seed: int, base: dict | None = None,
                    part: int = 0, **changes) -> list[DatasetSpec]:
    """The specs of a test set: healthy records and records per damper and level.

    Parameters
    ----------
    n_healthy : int
        Healthy records (0 for none).
    n_per_cell : int
        Records per (damper, level) cell (0 for none).
    seed : int
        The set's seed; the healthy spec gets ``sub_seed(seed, 2 part)``, the
        faulty one ``sub_seed(seed, 2 part + 1)``.
    base : dict, optional
        ``DatasetSpec`` keywords of the conditions (default :data:`HARD_CONDITIONS`).
    part : int
        Index 0-7 of this pair of specs within a larger set.
    **changes
        ``DatasetSpec`` fields to override.

    Returns
    -------
    list of DatasetSpec
        The healthy spec (if ``n_healthy``), then the faulty one (if ``n_per_cell``).
    """
    settings = {**(HARD_CONDITIONS if base is None else base), **changes}
    settings.pop("healthy_repeats", None)
    settings.pop("realisations", None)
    out = []
    if n_healthy:
        out.append(DatasetSpec(**{**settings, "corners": (), "combinations": (),
                                  "healthy": True, "realisations": n_healthy,
                                  "seed": sub_seed(seed, 2 * part)}))
    if n_per_cell:
        out.append(DatasetSpec(**{**settings, "healthy": False, "realisations": n_per_cell,
                                  "seed": sub_seed(seed, 2 * part + 1)}))
    return out


def widened_specs(n_healthy: int, n_per_cell: int, seed: int, **changes) -> list[DatasetSpec]:
    """The hard conditions over every (sampling rate, length) of :data:`WIDENED_FORMATS`.

    Each format gets ``n_healthy`` and ``n_per_cell`` divided by the number of
    formats (rounded up), so the whole set has about the counts asked for.

    Parameters
    ----------
    n_healthy, n_per_cell, seed
        As in :func:`condition_specs`.
    **changes
        ``DatasetSpec`` fields to override (not ``fs`` or ``length``).

    Returns
    -------
    list of DatasetSpec
        Healthy and faulty spec of each format, in :data:`WIDENED_FORMATS` order.
    """
    k = len(WIDENED_FORMATS)
    out = []
    for part, (fs, length) in enumerate(WIDENED_FORMATS):
        out += condition_specs(-(-n_healthy // k), -(-n_per_cell // k), seed, part=part,
                               **{**changes, "fs": fs, "length": length})
    return out
