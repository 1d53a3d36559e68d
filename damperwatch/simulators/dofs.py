"""The one map of degrees of freedom, corners, wheels and reference points.

Every module indexes the model through the names defined here, never through
bare integers.

Geometry and signs (``docs/conventions.md``): z is vertical, positive upwards;
x is the running direction; wheelset j = 1 leads, j = 2 trails; side k = 1 is at
lateral coordinate ``-b`` (suspension) / ``-e`` (contact), side k = 2 at ``+b`` /
``+e``.  Pitch ``theta_b`` is positive when the leading end rises, roll ``phi``
is positive when side 2 rises.  The frame point above corner jk therefore moves
as ``z_b + s_j a_b theta_b + y_k phi_b`` with ``s_1 = +1, s_2 = -1`` and
``y_1 = -b, y_2 = +b`` (paper eq. 23-24).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CORNERS",
    "DOFS",
    "N_DOF",
    "N_STATE",
    "POINTS",
    "POINT_TABLE",
    "SYMMETRIC_DOFS",
    "WHEELS",
    "ReferencePoint",
    "dof",
    "point",
    "point_index",
    "side_sign",
    "wheelset_sign",
]

#: The 11 degrees of freedom of the 22-state model, in matrix order.
DOFS: tuple[str, ...] = (
    "z_b",  # frame bounce [m]
    "theta_b",  # frame pitch [rad]
    "phi_b",  # frame roll [rad]
    "z_w1",  # leading wheelset bounce [m]
    "phi_w1",  # leading wheelset roll [rad]
    "z_w2",  # trailing wheelset bounce [m]
    "phi_w2",  # trailing wheelset roll [rad]
    "z_r11",  # track under wheel 11 [m]
    "z_r12",
    "z_r21",
    "z_r22",
)
N_DOF = len(DOFS)
N_STATE = 2 * N_DOF

#: DOFs of the paper's 16-state symmetric model (roll removed).
SYMMETRIC_DOFS: tuple[str, ...] = (
    "z_b", "theta_b", "z_w1", "z_w2", "z_r11", "z_r12", "z_r21", "z_r22",
)

#: Suspension corners (and wheels) "jk": wheelset j, side k.
CORNERS: tuple[str, ...] = ("11", "12", "21", "22")
WHEELS = CORNERS



@dataclass(frozen=True)
class ReferencePoint:
    """A point of the frame whose vertical acceleration is an output.

    Parameters
    ----------
    name : str
        Its name, e.g. ``"B21"``.
    corner : str or None
        The suspension corner "jk" it stands above; None for the frame centre B.
    """

    name: str
    corner: str | None = None

    @property
    def longitudinal(self) -> int:
        """``s_j``: +1 above the leading wheelset, -1 above the trailing one, 0 at B."""
        return 0 if self.corner is None else wheelset_sign(self.corner)

    @property
    def lateral(self) -> int:
        """Sign of the lateral coordinate: -1 side 1, +1 side 2, 0 at B."""
        return 0 if self.corner is None else side_sign(self.corner)

    def kinematics(self, a_b: float, b: float) -> dict[str, float]:
        """``z_P = z_b + s_j a_b theta_b + y_k phi_b``: coefficient per DOF name.

        Parameters
        ----------
        a_b : float
            Half wheelbase [m].
        b : float
            Half lateral distance between the suspensions [m].
        """
        out = {"z_b": 1.0}
        if self.corner is not None:
            out["theta_b"] = self.longitudinal * a_b
            out["phi_b"] = self.lateral * b
        return out


#: The paper's reference points, in output-row order: the frame centre, then the
#: frame above each corner.  Everything else (``POINTS``, the output matrix, the
#: file columns, the figures) derives from this table.
POINT_TABLE: tuple[ReferencePoint, ...] = (
    ReferencePoint("B"), *(ReferencePoint(f"B{c}", c) for c in CORNERS))
#: Names of the reference points, in output-row order.
POINTS: tuple[str, ...] = tuple(p.name for p in POINT_TABLE)
_POINT_INDEX = {p.name: i for i, p in enumerate(POINT_TABLE)}

_INDEX = {name: i for i, name in enumerate(DOFS)}


def dof(name: str) -> int:
    """Index of a degree of freedom in ``DOFS``.

    Parameters
    ----------
    name : str
        A name of ``DOFS``, e.g. ``"phi_b"``.

    Raises
    ------
    KeyError
        With the valid names, if ``name`` is not a DOF.
    """
    try:
        return _INDEX[name]
    except KeyError:
        raise KeyError(f"unknown degree of freedom {name!r}; valid: {DOFS}") from None


def point_index(name: str) -> int:
    """Output row of reference point ``name`` (its index in ``POINTS``).

    Parameters
    ----------
    name : str
        A name of ``POINTS``.

    Raises
    ------
    KeyError
        With the valid names, if ``name`` is not a point.
    """
    try:
        return _POINT_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown reference point {name!r}; valid: {POINTS}") from None


def point(name: str) -> ReferencePoint:
    """The :class:`ReferencePoint` named ``name``.

    Parameters
    ----------
    name : str
        A name of ``POINTS``.
    """
    return POINT_TABLE[point_index(name)]


def wheelset_sign(corner: str) -> int:
    """+1 for the leading wheelset (j = 1), -1 for the trailing one (j = 2).

    Parameters
    ----------
    corner : str
        Corner or wheel name ``"jk"``.
    """
    return 1 if corner[0] == "1" else -1


def side_sign(corner: str) -> int:
    """-1 for side k = 1, +1 for side k = 2 (sign of the lateral coordinate).

    Parameters
    ----------
    corner : str
        Corner or wheel name ``"jk"``.
    """
    return -1 if corner[1] == "1" else 1
