"""Physical parameters of the bogie-track model and the state of its four dampers.

All quantities are SI: kg, m, kg m^2, N/m, N s/m.  Defaults are Table 1 of the
reference paper (Minden-Deutz bogie at 140 km/h).  The few values the paper
leaves open are named here with the reason for the choice (see ``docs/model.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.dofs import CORNERS

__all__ = ["PARAMETER_INFO", "BogieParameters", "DamperState"]

#: Parameters that must be strictly positive, with their unit for messages.
_POSITIVE = {
    "m_b": "kg",
    "m_w": "kg",
    "m_r": "kg",
    "a_b": "m",
    "b": "m",
    "e": "m",
    "J_btheta": "kg m^2",
    "J_bphi": "kg m^2",
    "J_w": "kg m^2",
    "k_b": "N/m",
    "k_r": "N/m",
    "k_H": "N/m",
    "track_factor": "-",
}
_NON_NEGATIVE = {"c_b": "N s/m", "c_r": "N s/m"}

#: ``name -> (unit, meaning, source)`` of every parameter, in field order: the
#: one table the vehicle-file template (``damperwatch vehicle --template``) and
#: its messages are derived from (``docs/model.md`` section 9 gives the reasons).
PARAMETER_INFO: dict[str, tuple[str, str, str]] = {
    "m_b": ("kg", "bogie frame mass", "Table 1 (Minden-Deutz bogie frame)"),
    "m_w": ("kg", "wheelset mass", "Table 1"),
    "m_r": ("kg", "track mass under each wheel", "Table 1"),
    "a_b": ("m", "half wheelbase (wheelbase 2 a_b)", "Table 1"),
    "b": ("m", "lateral half-base of the primary suspension", "Table 1"),
    "e": ("m", "lateral half-distance of the wheel-rail contacts", "Table 1"),
    "J_btheta": ("kg m^2", "frame pitch moment of inertia", "Table 1"),
    "J_bphi": ("kg m^2", "frame roll moment of inertia", "Table 1"),
    "J_w": ("kg m^2", "wheelset roll moment of inertia",
            "chosen: not in Table 1, a 1400 kg wheelset (docs/model.md)"),
    "k_b": ("N/m", "primary suspension stiffness per corner", "Table 1"),
    "c_b": ("N s/m", "reference primary damping per corner", "Table 1"),
    "k_r": ("N/m", "track stiffness constant", "Table 1"),
    "c_r": ("N s/m", "track damping constant", "Table 1"),
    "k_H": ("N/m", "linearised Hertzian contact stiffness per wheel", "Table 1"),
    "track_factor": ("-", "track under each wheel: track_factor k_r, track_factor c_r",
                     "chosen: 2, the paper's text (1 reads its equations 17-18)"),
}


def _check_finite(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ParameterError(f"parameter {name} must be a finite number, got {value!r}")


@dataclass(frozen=True)
class BogieParameters:
    """Inertial, geometric, elastic and damping parameters of the bogie and track.

    Parameters
    ----------
    m_b : float
        Bogie frame mass [kg].
    m_w : float
        Wheelset mass [kg].
    m_r : float
        Equivalent track mass under each wheel [kg].
    a_b : float
        Half wheelbase [m]; the wheelbase is ``2 a_b``.
    b : float
        Lateral half-base of the primary suspension [m].
    e : float
        Lateral half-distance between the wheel-rail contact points [m].
    J_btheta : float
        Frame pitch moment of inertia [kg m^2].
    J_bphi : float
        Frame roll moment of inertia [kg m^2].
    J_w : float
        Wheelset roll moment of inertia [kg m^2].  Not given by the paper: 700 kg m^2
        is the value of a 1400 kg wheelset (two 350 kg wheels at +/-0.75 m, each
        ``m (r^2/4 + e^2)`` with r = 0.46 m, plus a 700 kg, 2.2 m axle ``m L^2/12``).
    k_b : float
        Primary suspension stiffness per corner [N/m].
    c_b : float
        Reference primary damping constant per corner [N s/m].
    k_r : float
        Track stiffness constant of Table 1 [N/m].
    c_r : float
        Track damping constant of Table 1 [N s/m].
    k_H : float
        Linearised Hertzian contact stiffness per wheel [N/m].
    track_factor : float
        The track under each wheel has stiffness ``track_factor * k_r`` and damping
        ``track_factor * c_r``.  The paper's text says ``2 k_r`` and ``2 c_r`` per
        wheel, its equations (17)-(18) mix ``2 c_r`` with ``k_r``; the default 2.0
        follows the text, 1.0 gives the other reading.
    """

    m_b: float = 2700.0
    m_w: float = 1400.0
    m_r: float = 175.0
    a_b: float = 1.25
    b: float = 1.0
    e: float = 0.75
    J_btheta: float = 1728.0
    J_bphi: float = 1323.0
    J_w: float = 700.0
    k_b: float = 0.616e6
    c_b: float = 9.05e3
    k_r: float = 70e6
    c_r: float = 60e3
    k_H: float = 1500e6
    track_factor: float = 2.0

    def __post_init__(self) -> None:
        for name, unit in _POSITIVE.items():
            value = getattr(self, name)
            _check_finite(name, value)
            if value <= 0:
                raise ParameterError(
                    f"parameter {name} must be > 0 {unit}, got {value!r}"
                )
        for name, unit in _NON_NEGATIVE.items():
            value = getattr(self, name)
            _check_finite(name, value)
            if value < 0:
                raise ParameterError(
                    f"parameter {name} must be >= 0 {unit}, got {value!r}"
                )

    def with_changes(self, **changes: float) -> BogieParameters:
        """Return a copy with some parameters replaced (validated again).

        Parameters
        ----------
        **changes : float
            New values by parameter name, SI units.

        Raises
        ------
        ParameterError
            If a name is not a parameter or a value is out of range.
        """
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ParameterError(
                f"unknown bogie parameter(s) {unknown}; valid names are {sorted(known)}"
            )
        return replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """All parameters as a plain ``{name: value}`` dict (SI units)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_dict(cls, values: Mapping[str, float]) -> BogieParameters:
        """Parameters from a ``{name: value}`` mapping (SI units); names left out keep Table 1.

        The inverse of :meth:`to_dict`: ``BogieParameters.from_dict(p.to_dict()) == p``.

        Parameters
        ----------
        values : mapping of str to float
            Values by parameter name (the field names, e.g. ``{"m_b": 3100.0}``).

        Raises
        ------
        ParameterError
            Naming the first unknown name, a value that is not a number (a
            string, a bool, a list), or a value out of range.
        """
        if not isinstance(values, Mapping):
            raise ParameterError(f"bogie parameters must be a mapping of name to value, "
                                 f"got a {type(values).__name__}")
        known = [f.name for f in fields(cls)]
        for name, value in values.items():
            if name not in known:
                raise ParameterError(
                    f"unknown bogie parameter {name!r}; valid names are {', '.join(known)}")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(
                    f"parameter {name} must be a number in {PARAMETER_INFO[name][0]}, got "
                    f"{value!r} ({type(value).__name__})")
        return cls(**{name: float(value) for name, value in values.items()})

    def damping_ratio(self, damper: DamperState | None = None) -> float:
        """Damping ratio of the suspension, eq. (45) of the paper.

        ``zeta = (c_11 + c_12 + c_21 + c_22) / (2 sqrt(4 k_b m_b))``.

        Parameters
        ----------
        damper : DamperState, optional
            Damping fractions of the four corners; healthy by default.
        """
        fractions = (damper or DamperState()).damping
        return self.c_b * sum(fractions) / (2.0 * math.sqrt(4.0 * self.k_b * self.m_b))


def _corner_tuple(name: str, values: Mapping[str, float] | None, upper: float | None) -> tuple:
    values = dict(values or {})
    unknown = sorted(set(values) - set(CORNERS))
    if unknown:
        raise ParameterError(
            f"unknown damper name(s) {unknown} in {name}; valid names are {list(CORNERS)}"
        )
    out = []
    for corner in CORNERS:
        value = values.get(corner, 1.0)
        _check_finite(f"{name}[{corner!r}]", value)
        if value < 0 or (upper is not None and value > upper):
            bound = f"[0, {upper:g}]" if upper is not None else ">= 0"
            raise ParameterError(
                f"{name} of corner {corner} must be in {bound}, got {value!r}"
            )
        out.append(float(value))
    return tuple(out)


@dataclass(frozen=True, init=False)
class DamperState:
    """Damping and spring fractions of the four primary suspension corners.

    Corner ``"jk"``: j = 1 leading / 2 trailing wheelset, k = 1 / 2 side.  A
    fraction multiplies the reference value ``c_b`` (or ``k_b``).

    Parameters
    ----------
    damping : mapping of str to float, optional
        Remaining damping fraction per corner, in [0, 1] (1 = healthy, 0 = a
        damper that has failed completely).  Corners not named keep 1.0.  With
        ``allow_above_one`` a healthy damper may sit above nominal (tolerance).
    stiffness : mapping of str to float, optional
        Spring fraction per corner, > 0 (manufacturing tolerance); default 1.0.
    allow_above_one : bool
        Accept damping fractions up to 2 (a healthy damper on the high side of
        its tolerance).  Default False: fractions outside [0, 1] are an error.

    Examples
    --------
    >>> DamperState({"11": 0.4}).damping
    (0.4, 1.0, 1.0, 1.0)
    """

    damping: tuple[float, float, float, float] = field(default=(1.0, 1.0, 1.0, 1.0))
    stiffness: tuple[float, float, float, float] = field(default=(1.0, 1.0, 1.0, 1.0))

    def __init__(
        self,
        damping: Mapping[str, float] | None = None,
        stiffness: Mapping[str, float] | None = None,
        *,
        allow_above_one: bool = False,
    ) -> None:
        damp = _corner_tuple("damping fraction", damping, 2.0 if allow_above_one else 1.0)
        stiff = _corner_tuple("spring fraction", stiffness, None)
        if any(s == 0 for s in stiff):
            raise ParameterError("spring fraction of every corner must be > 0")
        object.__setattr__(self, "damping", damp)
        object.__setattr__(self, "stiffness", stiff)

    @property
    def is_symmetric(self) -> bool:
        """True when all four dampers and all four springs are equal (16-DOF case)."""
        return len(set(self.damping)) == 1 and len(set(self.stiffness)) == 1

    @property
    def failed(self) -> str:
        """Label of the degraded damper(s): ``"none"``, ``"11"`` ... or ``"11+22"``.

        A damper counts as degraded when it keeps less than 0.995 of ``c_b``.
        """
        names = [c for c, f in zip(CORNERS, self.damping) if f < 0.995]
        return "+".join(names) if names else "none"

    def damping_dict(self) -> dict[str, float]:
        """Damping fractions as ``{"11": ..., "12": ..., "21": ..., "22": ...}``."""
        return dict(zip(CORNERS, self.damping))

    def stiffness_dict(self) -> dict[str, float]:
        """Spring fractions as ``{"11": ..., "12": ..., "21": ..., "22": ...}``."""
        return dict(zip(CORNERS, self.stiffness))
