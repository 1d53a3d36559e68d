"""What a synthetic dataset contains: :class:`DatasetSpec`, every generation setting.

A dataset is a grid of *cells* times a number of independent realisations:

``states x speeds x sigmas x syntheses x cross_levels x realisations``

in that order (C order, the last axis fastest; :meth:`DatasetSpec.cell` maps a
record index to its cell).  A grid axis is a tuple of values; a quantity given
as a :class:`Range` contributes one cell and is drawn uniformly per record.
All quantities are SI (m, m/s^2, Hz) except speeds, in km/h as everywhere in
damperwatch's interface.
"""

from __future__ import annotations

import itertools
import math
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.dofs import CORNERS, POINTS
from damperwatch.simulators.parameters import BogieParameters
from damperwatch.simulators.track import QUALITY_SIGMA, SYNTHESES, TrackSettings

__all__ = ["DEFAULT_LEVELS", "PERTURBABLE", "DatasetSpec", "Range", "State"]

#: Remaining damping of a degraded damper in the paper's Figure 9 (fraction of c_b).
DEFAULT_LEVELS: tuple[float, ...] = (0.8, 0.6, 0.4, 0.2, 0.0)

#: Parameters a relative perturbation applies to by default: the inertial,
#: elastic and damping constants.  The geometry (a_b, b, e) is known from
#: drawings and ``track_factor`` is a modelling choice, so they stay fixed.
PERTURBABLE: tuple[str, ...] = (
    "m_b", "m_w", "m_r", "J_btheta", "J_bphi", "J_w", "k_b", "c_b", "k_r", "c_r", "k_H",
)

_TRACK_DEFAULTS = TrackSettings()


@dataclass(frozen=True)
class Range:
    """A closed interval ``[low, high]`` drawn uniformly, once per record.

    Parameters
    ----------
    low, high : float
        Bounds, in the unit of the quantity the range stands for.
    """

    low: float
    high: float

    def __post_init__(self) -> None:
        for name in ("low", "high"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ParameterError(f"range bound {name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.low > self.high:
            raise ParameterError(f"range low {self.low:g} is above high {self.high:g}")

    def to_dict(self) -> dict:
        """``{"range": [low, high]}``."""
        return {"range": [self.low, self.high]}


@dataclass(frozen=True)
class State:
    """One damper state of the grid: which damper(s) degraded, to what level.

    Attributes
    ----------
    failed : str
        ``"none"``, a corner ``"21"`` or a combination ``"11+22"``.
    level : float
        Remaining damping of the degraded damper(s), fraction of c_b (1.0 for none).
    repeat : int
        For the healthy state repeated ``healthy_repeats`` times: which copy.
    """

    failed: str
    level: float
    repeat: int = 0

    @property
    def corners(self) -> tuple[str, ...]:
        """The degraded corners (empty for a healthy bogie)."""
        return () if self.failed == "none" else tuple(self.failed.split("+"))


def _number(name: str, value, *, low: float | None = None, high: float | None = None,
            low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    value = float(value)
    if low is not None and (value < low or (low_open and value == low)):
        raise ParameterError(f"{name} must be {'>' if low_open else '>='} {low:g}, got {value:g}")
    if high is not None and value > high:
        raise ParameterError(f"{name} must be <= {high:g}, got {value:g}")
    return value


def _axis(name: str, value, unit: str, *, low: float, high: float, low_open: bool,
          named: Mapping[str, float] | None = None):
    """Normalise a grid axis (tuple of floats) or a Range, validating each value."""
    if isinstance(value, Mapping) and set(value) == {"range"}:
        value = Range(*value["range"])
    if isinstance(value, Range):
        for bound in (value.low, value.high):
            _number(f"{name} range bound [{unit}]", bound, low=low, high=high, low_open=low_open)
        return value
    if isinstance(value, (str, int, float)):
        value = (value,)
    out = []
    for item in value:
        if isinstance(item, str):
            key = item.strip().upper()
            if named is None or key not in named:
                choices = f"; use a number or one of {sorted(named)}" if named else ""
                raise ParameterError(f"{name} value {item!r} is not a number{choices}")
            item = named[key]
        out.append(_number(f"{name} [{unit}]", item, low=low, high=high, low_open=low_open))
    if not out:
        raise ParameterError(f"{name} needs at least one value")
    if len(set(out)) != len(out):
        raise ParameterError(f"{name} values repeat: {out}")
    return tuple(out)


def _axis_to_json(value):
    return value.to_dict() if isinstance(value, Range) else list(value)


def _axis_size(value) -> int:
    return 1 if isinstance(value, Range) else len(value)


def _axis_min(value) -> float:
    return value.low if isinstance(value, Range) else min(value)


def _axis_max(value) -> float:
    return value.high if isinstance(value, Range) else max(value)


def _combination(text, where: str) -> str:
    parts = text.split("+") if isinstance(text, str) else list(text)
    parts = [p.strip() for p in parts]
    bad = [p for p in parts if p not in CORNERS]
    if bad or len(parts) != len(set(parts)) or len(parts) < 2:
        raise ParameterError(
            f"{where} entry {text!r} must name two or more different dampers among "
            f"{list(CORNERS)}, e.g. '11+22'"
        )
    return "+".join(sorted(parts, key=CORNERS.index))


@dataclass(frozen=True)
class DatasetSpec:
    """Every setting that produces a synthetic dataset, validated on construction.

    Parameters
    ----------
    corners : tuple of str
        Dampers degraded one at a time (default all four, ``CORNERS``).
    levels : tuple of float
        Remaining damping of a degraded damper, fraction of c_b, each in [0, 1)
        (default the paper's 0.8, 0.6, 0.4, 0.2, 0).
    healthy : bool
        Include the healthy bogie (label ``"none"``).
    healthy_repeats : int
        The healthy state appears this many times per cell (with independent
        realisations), e.g. ``len(levels)`` to balance it against each damper.
    combinations : tuple of str, or "pairs"
        Dampers degraded together, each at every level, e.g. ``("11+22",)``;
        ``"pairs"`` means all six pairs.  Default none.
    speeds : tuple of float or Range
        Running speeds [km/h]: a grid axis, or a range drawn per record.
    sigma : tuple of float (or "QN1"/"QN2") or Range
        Standard deviation of the vertical level over 3-25 m [m].
    synthesis : tuple of str
        ``"paper"`` (fixed amplitudes, random phases), ``"gaussian"``, or both;
        ``"both"`` is accepted.
    cross_level : tuple of float or Range
        Standard deviation of the cross-level over 3-25 m [m]; 0 = rails alike.
    damper_tolerance, spring_tolerance : float
        Manufacturing tolerance of the healthy dampers and of all springs: each
        corner's fraction is drawn uniformly in ``[1 - tol, 1 + tol]`` per record
        (e.g. 0.05 for +/-5 %).  Degraded dampers keep their exact level.
    noise_abs : float
        Standard deviation of white sensor noise [m/s^2].
    noise_rel : float
        Standard deviation of white sensor noise as a fraction of each channel's
        clean RMS (after the lead-in).  Both noises are independent and add.
    length : float
        Track length [m] (paper: 2000 m).
    fs : float
        Sampling rate [Hz].
    realisations : int
        Independent track realisations per cell.
    seed : int
        Dataset seed; record ``i`` depends on ``(seed, i)`` only.
    params : BogieParameters, optional
        Nominal parameters of the simulated bogie (default Table 1).
    parameter_perturbation : float
        Relative perturbation of the parameters named in ``perturbed``, drawn
        uniformly in ``[1 - p, 1 + p]`` per record and parameter: a test bogie
        that differs somewhat from a detector's nominal model.  In [0, 0.5].
    perturbed : tuple of str
        Parameters the perturbation applies to (default ``PERTURBABLE``).
    paired : bool
        If True, all damper states of one (speed, sigma, synthesis,
        cross-level, realisation) cell run over the same track and speed draw,
        so states can be compared record by record.
    channels : tuple of str
        Points stored, a subset of ``POINTS`` (default all five).
    perturbation_widths : mapping of str to float
        Per-parameter relative widths that replace ``parameter_perturbation``
        for the parameters named, e.g. ``{"J_w": 0.3}``; each name must be in
        ``perturbed``, each width in [0, 0.5].  Default none.  Stored as a tuple
        of ``(name, width)`` pairs in ``perturbed`` order (hashable, comparable).
    track_factors : tuple of float
        If given, each record's ``track_factor`` (the track under each wheel has
        ``track_factor * k_r``, ``track_factor * c_r``) is drawn uniformly among
        these values, e.g. ``(1.0, 2.0)`` for both readings of Table 1.  Default
        empty: ``params.track_factor``.
    cross_level_zero_share : float
        Probability in [0, 1] that a record's rails are alike (cross-level
        exactly 0) whatever ``cross_level`` says.  Default 0.
    speed_error, speed_bias : float
        The *logged* speed handed to the detectors (label ``speed_kmh``, the
        record's ``speed_kmh``) is the true one (label ``true_speed_kmh``, the
        speed simulated) times ``1 + speed_bias + speed_error * u``, ``u``
        uniform in [-1, 1] per record: e.g. ``speed_error=0.03`` for a speed
        known to +/-3 %, ``speed_bias=-0.05`` for one 5 % low.  Each in
        [-0.5, 0.5] (``speed_error`` >= 0).  Default 0: the exact speed.
    n_components, wavelength_min, wavelength_max, smoothing_length
        Track synthesis constants; see :class:`~damperwatch.simulators.TrackSettings`
        (``n_components=None``: a track that does not repeat within ``length``).
    speed_ramp : float
        Change of speed over each record [km/h]: a record's speed (from
        ``speeds``) is its speed at the start, changing linearly with distance to
        ``speed + speed_ramp`` at the end (negative: braking); the records carry
        a ``speed_trace``.  0 (default): constant speed.

    Examples
    --------
    >>> spec = DatasetSpec(speeds=(120.0, 140.0), realisations=2)
    >>> spec.n_records
    84
    """

    corners: tuple[str, ...] = CORNERS
    levels: tuple[float, ...] = DEFAULT_LEVELS
    healthy: bool = True
    healthy_repeats: int = 1
    combinations: tuple[str, ...] = ()
    speeds: tuple[float, ...] | Range = (140.0,)
    sigma: tuple[float, ...] | Range = (QUALITY_SIGMA["QN1"],)
    synthesis: tuple[str, ...] = ("paper",)
    cross_level: tuple[float, ...] | Range = (0.0,)
    damper_tolerance: float = 0.0
    spring_tolerance: float = 0.0
    noise_abs: float = 0.0
    noise_rel: float = 0.0
    length: float = 2000.0
    fs: float = 500.0
    realisations: int = 1
    seed: int = 0
    params: BogieParameters = field(default_factory=BogieParameters)
    parameter_perturbation: float = 0.0
    perturbed: tuple[str, ...] = PERTURBABLE
    paired: bool = False
    channels: tuple[str, ...] = POINTS
    n_components: int | None = _TRACK_DEFAULTS.n_components
    wavelength_min: float = _TRACK_DEFAULTS.wavelength_min
    wavelength_max: float = _TRACK_DEFAULTS.wavelength_max
    smoothing_length: float = _TRACK_DEFAULTS.smoothing_length
    perturbation_widths: Mapping[str, float] | tuple[tuple[str, float], ...] = ()
    track_factors: tuple[float, ...] = ()
    cross_level_zero_share: float = 0.0
    speed_error: float = 0.0
    speed_bias: float = 0.0
    speed_ramp: float = 0.0

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        corners = (self.corners,) if isinstance(self.corners, str) else tuple(self.corners)
        bad = [c for c in corners if c not in CORNERS]
        if bad or len(set(corners)) != len(corners):
            raise ParameterError(
                f"corners {list(corners)} must be distinct names among {list(CORNERS)}")
        set_("corners", tuple(sorted(corners, key=CORNERS.index)))
        levels = _axis("levels", self.levels, "fraction of c_b", low=0.0, high=1.0,
                       low_open=False, named=None)
        if isinstance(levels, Range) or any(v >= 1.0 for v in levels):
            raise ParameterError(
                f"levels must be a list of remaining damping fractions in [0, 1), got "
                f"{self.levels!r} (1.0 is the healthy state, included by healthy=True)")
        set_("levels", levels)
        for name in ("healthy", "paired"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be True or False, got {getattr(self, name)!r}")
        for name, low in (("healthy_repeats", 1), ("realisations", 1), ("seed", 0),
                          ("n_components", 2)):
            value = getattr(self, name)
            if name == "n_components" and value is None:  # as many as the length needs
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ParameterError(f"{name} must be an integer >= {low}, got {value!r}")
        combos = self.combinations
        if isinstance(combos, str) and combos == "pairs":
            combos = tuple("+".join(p) for p in itertools.combinations(CORNERS, 2))
        elif isinstance(combos, str):
            combos = (combos,)
        combos = tuple(_combination(c, "combinations") for c in combos)
        if len(set(combos)) != len(combos):
            raise ParameterError(f"combinations repeat: {list(combos)}")
        set_("combinations", combos)
        set_("speeds", _axis("speeds", self.speeds, "km/h", low=0.0, high=500.0, low_open=True))
        for name, named in (("sigma", QUALITY_SIGMA), ("cross_level", None)):
            try:
                set_(name, _axis(name, getattr(self, name), "m", low=0.0, high=0.05,
                                 low_open=name == "sigma", named=named))
            except ParameterError as exc:
                if "<= 0.05" in str(exc):
                    raise ParameterError(f"{exc}: track irregularities are 1-3 mm; give them "
                                         "in metres, e.g. 1.4e-3") from None
                raise
        synth = (self.synthesis,) if isinstance(self.synthesis, str) else tuple(self.synthesis)
        if synth == ("both",):
            synth = SYNTHESES
        bad = [s for s in synth if s not in SYNTHESES]
        if bad or not synth or len(set(synth)) != len(synth):
            raise ParameterError(
                f"synthesis {list(synth)} must be distinct names among {list(SYNTHESES)} "
                "(or 'both')")
        set_("synthesis", synth)
        for name, high in (("damper_tolerance", 0.5), ("spring_tolerance", 0.5),
                           ("parameter_perturbation", 0.5), ("noise_rel", 10.0),
                           ("noise_abs", 100.0)):
            set_(name, _number(name, getattr(self, name), low=0.0, high=high))
        set_("length", _number("length [m]", self.length, low=0.0, low_open=True))
        set_("fs", _number("fs [Hz]", self.fs, low=0.0, low_open=True))
        if isinstance(self.params, Mapping):
            set_("params", BogieParameters(**self.params))
        if not isinstance(self.params, BogieParameters):
            raise ParameterError(f"params must be BogieParameters, got {type(self.params)}")
        perturbed = (self.perturbed,) if isinstance(self.perturbed, str) else tuple(self.perturbed)
        known = set(self.params.to_dict())
        bad = sorted(set(perturbed) - known)
        if bad or len(set(perturbed)) != len(perturbed):
            raise ParameterError(
                f"perturbed {list(perturbed)} must be distinct parameter names among "
                f"{sorted(known)}")
        set_("perturbed", perturbed)
        widths = self.perturbation_widths
        if not isinstance(widths, Mapping):
            widths = dict(widths)  # pairs, as stored
        bad = sorted(set(widths) - set(perturbed))
        if bad:
            raise ParameterError(
                f"perturbation_widths names {bad}, which are not in perturbed; add them to "
                f"perturbed or drop them")
        set_("perturbation_widths", tuple(
            (p, _number(f"perturbation width of {p}", widths[p], low=0.0, high=0.5))
            for p in perturbed if p in widths))
        factors = self.track_factors
        factors = (factors,) if isinstance(factors, (int, float)) else tuple(factors)
        factors = tuple(_number("track_factors", f, low=0.0, low_open=True) for f in factors)
        if len(set(factors)) != len(factors):
            raise ParameterError(f"track_factors repeat: {list(factors)}")
        set_("track_factors", factors)
        set_("cross_level_zero_share", _number("cross_level_zero_share",
                                               self.cross_level_zero_share, low=0.0, high=1.0))
        set_("speed_error", _number("speed_error", self.speed_error, low=0.0, high=0.5))
        set_("speed_bias", _number("speed_bias", self.speed_bias, low=-0.5, high=0.5))
        if self.speed_bias - self.speed_error <= -0.9:
            raise ParameterError("speed_bias - speed_error must be > -0.9")
        channels = (self.channels,) if isinstance(self.channels, str) else tuple(self.channels)
        bad = [c for c in channels if c not in POINTS]
        if bad or not channels or len(set(channels)) != len(channels):
            raise ParameterError(
                f"channels {list(channels)} must be distinct points among {list(POINTS)}")
        set_("channels", channels)
        # Let TrackSettings check the synthesis constants and the sigma / length values.
        self.track_settings(_axis_min(self.sigma), _axis_max(self.cross_level),
                            self.synthesis[0])
        if not self.states:
            raise ParameterError("the dataset has no damper state: enable healthy, or give "
                                 "corners or combinations with levels")
        set_("speed_ramp", _number("speed_ramp [km/h]", self.speed_ramp, low=-500.0,
                                   high=500.0))
        ends = (_axis_min(self.speeds) + self.speed_ramp, _axis_max(self.speeds) + self.speed_ramp)
        if self.speed_ramp and not (min(ends) > 0 and max(ends) <= 500):
            raise ParameterError(f"speed_ramp {self.speed_ramp:g} km/h takes the speeds to "
                                 f"{min(ends):g}-{max(ends):g} km/h; they must stay in (0, 500]")

    # ------------------------------------------------------------------ grid
    @cached_property  # a frozen spec: computed once (cell() needs it for every record)
    def states(self) -> tuple[State, ...]:
        """Damper states, in grid order: healthy copies, single dampers, combinations."""
        out = [State("none", 1.0, k) for k in range(self.healthy_repeats)] if self.healthy else []
        out += [State(c, lvl) for c in self.corners for lvl in self.levels]
        out += [State(c, lvl) for c in self.combinations for lvl in self.levels]
        return tuple(out)

    @cached_property
    def shape(self) -> tuple[int, int, int, int, int, int]:
        """Grid shape ``(states, speeds, sigmas, syntheses, cross_levels, realisations)``."""
        return (len(self.states), _axis_size(self.speeds), _axis_size(self.sigma),
                len(self.synthesis), _axis_size(self.cross_level), self.realisations)

    @property
    def n_records(self) -> int:
        """Number of records in the dataset."""
        return math.prod(self.shape)

    def cell(self, index: int) -> dict:
        """Grid coordinates of record ``index``.

        Parameters
        ----------
        index : int
            Record index, ``0 <= index < n_records``.

        Returns
        -------
        dict
            ``state`` (:class:`State`), ``speed``, ``sigma``, ``synthesis``,
            ``cross_level`` (indices into the axes; 0 for a Range), ``realisation``
            (index within the cell, counting the healthy copies), ``environment``
            (flat index of the cell without the damper state, for ``paired``).
        """
        try:
            position = -1 if isinstance(index, bool) else operator.index(index)
        except TypeError:
            position = -1
        if not 0 <= position < self.n_records:
            raise ParameterError(
                f"record index must be an integer in [0, {self.n_records}), got {index!r}")
        index = position
        s, v, g, y, c, r = _unravel(index, self.shape)
        state = self.states[s]
        realisation = state.repeat * self.realisations + r
        env_shape = (*self.shape[1:5], self.realisations * self.healthy_repeats)
        environment = _ravel((v, g, y, c, realisation), env_shape)
        return {"state": state, "speed": v, "sigma": g, "synthesis": y, "cross_level": c,
                "realisation": realisation, "environment": environment}

    @property
    def max_speed_kmh(self) -> float:
        """Highest speed of the dataset [km/h] (the end of a rising ``speed_ramp`` included)."""
        return _axis_max(self.speeds) + max(self.speed_ramp, 0.0)

    @property
    def min_speed_kmh(self) -> float:
        """Lowest speed of the dataset [km/h]."""
        return _axis_min(self.speeds)

    def n_samples(self, speed_kmh: float) -> int:
        """Samples per channel of a record at ``speed_kmh`` (the simulator's rule).

        Parameters
        ----------
        speed_kmh : float
            Running speed [km/h].
        """
        if self.speed_ramp:
            from damperwatch.simulators.variable_speed import SpeedProfile

            ramp = SpeedProfile.ramp(speed_kmh, speed_kmh + self.speed_ramp, self.length)
            return math.floor(ramp.duration(self.length) * self.fs + 1e-9) + 1
        return round(self.length / (speed_kmh / 3.6) * self.fs) + 1

    @property
    def max_samples(self) -> int:
        """Samples per channel of the longest record (lowest speed)."""
        return self.n_samples(self.min_speed_kmh)

    def track_settings(self, sigma: float, cross_level: float, synthesis: str) -> TrackSettings:
        """The :class:`TrackSettings` of one record.

        Parameters
        ----------
        sigma : float
            Standard deviation of the vertical level over 3-25 m [m].
        cross_level : float
            Standard deviation of the cross-level over 3-25 m [m].
        synthesis : {"paper", "gaussian"}
        """
        return TrackSettings(length=self.length, sigma=sigma, synthesis=synthesis,
                             n_components=self.n_components,
                             wavelength_min=self.wavelength_min,
                             wavelength_max=self.wavelength_max,
                             smoothing_length=self.smoothing_length,
                             cross_level_sigma=cross_level)

    def _track_components(self) -> str:
        """How many spectral components the track has and where it repeats."""
        track = self.track_settings(1e-3, 0.0, self.synthesis[0])
        repeat = ("does not repeat" if track.period >= self.length - 1e-6
                  else f"repeats every {track.period:.0f} m")
        return f"{track.component_count} components, {repeat}"

    # ----------------------------------------------------------- serialising
    def to_dict(self) -> dict:
        """All settings as JSON-ready plain types (ranges as ``{"range": [lo, hi]}``)."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "params":
                value = value.to_dict()
            elif f.name in ("speeds", "sigma", "cross_level", "levels"):
                value = _axis_to_json(value)
            elif f.name == "perturbation_widths":
                value = dict(value)
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> DatasetSpec:
        """Inverse of :meth:`to_dict`; unknown keys are an error.

        Parameters
        ----------
        data : mapping
            As returned by :meth:`to_dict` (lists for tuples).

        Raises
        ------
        ParameterError
            If a key is unknown or a value invalid.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParameterError(
                f"unknown dataset setting(s) {unknown}; valid names are {sorted(known)}")
        kwargs = {}
        for name, value in data.items():
            if isinstance(value, list):
                value = tuple(value)
            kwargs[name] = value
        if "params" in kwargs:
            kwargs["params"] = BogieParameters(**kwargs["params"])
        return cls(**kwargs)

    def perturbation_width(self, name: str) -> float:
        """Relative half-width of the perturbation of parameter ``name`` (0 if not perturbed).

        Parameters
        ----------
        name : str
            A :class:`~damperwatch.simulators.BogieParameters` field name.
        """
        if name not in self.perturbed:
            return 0.0
        return dict(self.perturbation_widths).get(name, self.parameter_perturbation)

    def differences(self, other: DatasetSpec) -> list[str]:
        """Human-readable list of the settings that differ from ``other``.

        Parameters
        ----------
        other : DatasetSpec
            The settings to compare with (shown second).
        """
        a, b = self.to_dict(), other.to_dict()
        return [f"{k}: {a[k]!r} vs {b[k]!r}" for k in a if a[k] != b[k]]

    def summary(self) -> str:
        """A few lines describing the dataset, for the command line."""
        def axis(value, scale=1.0, unit=""):
            if isinstance(value, Range):
                return f"drawn in [{value.low * scale:g}, {value.high * scale:g}]{unit}"
            return ", ".join(f"{v * scale:g}" for v in value) + unit

        states = len(self.states)
        lines = [
            f"{self.n_records} records = {states} damper states x {self.shape[1]} speed(s) x "
            f"{self.shape[2]} sigma(s) x {self.shape[3]} synthesis x {self.shape[4]} "
            f"cross-level(s) x {self.realisations} realisation(s)",
            f"dampers {', '.join(self.corners) or '-'} at levels "
            f"{', '.join(f'{v:g}' for v in self.levels)} of c_b"
            + (f"; combinations {', '.join(self.combinations)}" if self.combinations else "")
            + (f"; healthy x{self.healthy_repeats}" if self.healthy else "; no healthy"),
            f"speeds {axis(self.speeds, unit=' km/h')}; sigma {axis(self.sigma, 1e3, ' mm')}; "
            f"synthesis {', '.join(self.synthesis)}; cross-level "
            f"{axis(self.cross_level, 1e3, ' mm')}",
            f"tolerance dampers +/-{self.damper_tolerance:.0%}, springs "
            f"+/-{self.spring_tolerance:.0%}; parameter perturbation "
            f"+/-{self.parameter_perturbation:.0%}; noise {self.noise_abs:g} m/s^2 + "
            f"{self.noise_rel:.0%} of RMS"
            + "".join(f"; {p} +/-{w:.0%}" for p, w in self.perturbation_widths)
            + (f"; track_factor drawn in {list(self.track_factors)}" if self.track_factors
               else "")
            + (f"; rails alike in {self.cross_level_zero_share:.0%} of records"
               if self.cross_level_zero_share else "")
            + (f"; logged speed {self.speed_bias:+.0%} +/-{self.speed_error:.0%}"
               if self.speed_error or self.speed_bias else ""),
            f"track {self.length:g} m ({self._track_components()}), fs {self.fs:g} Hz, "
            f"channels {', '.join(self.channels)}, seed {self.seed}"
            + (", paired tracks" if self.paired else ""),
        ]
        return "\n".join(lines)


def _unravel(index: int, shape: Sequence[int]) -> tuple[int, ...]:
    out = []
    for size in reversed(shape):
        index, rem = divmod(index, size)
        out.append(rem)
    return tuple(reversed(out))


def _ravel(coords: Sequence[int], shape: Sequence[int]) -> int:
    index = 0
    for c, size in zip(coords, shape):
        index = index * size + c
    return index
