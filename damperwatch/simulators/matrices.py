"""Mass, damping and stiffness matrices of the bogie-track model, from energy.

Every elastic or viscous element acts on one *elongation* that is a linear
combination of the generalised coordinates, ``delta = g . q`` (minus the track
irregularity for a contact spring).  With the kinetic energy
``T = 1/2 qdot' M qdot``, the potential energy ``V = 1/2 sum k (g.q - eta)^2`` and
the Rayleigh function ``R = 1/2 sum c (g.qdot)^2``, Lagrange's equations give

    M qddot + C qdot + K q = B_u eta,
    K = sum k g g',  C = sum c g g',  B_u[:, wheel] = k_H g_contact(wheel),

so M, C and K are symmetric by construction.  ``docs/model.md`` lists the
elements and compares them with the printed equations of the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.simulators.dofs import (
    CORNERS,
    DOFS,
    N_DOF,
    POINT_TABLE,
    SYMMETRIC_DOFS,
    dof,
    side_sign,
    wheelset_sign,
)
from damperwatch.simulators.parameters import BogieParameters, DamperState

__all__ = [
    "STANDARD_GRAVITY",
    "Element",
    "ModelMatrices",
    "assemble",
    "elements",
    "point_vectors",
    "symmetric_projection",
]

#: Standard gravity [m/s^2], used for statics and for g units.
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class Element:
    """One spring-damper pair acting on the elongation ``g . q``.

    Attributes
    ----------
    name : str
        ``"suspension 11"``, ``"contact 21"``, ``"track 12"`` ...
    g : ndarray, shape (11,)
        Elongation coefficients over ``DOFS`` (dimensionless or m/rad).
    k : float
        Stiffness [N/m].
    c : float
        Damping constant [N s/m].
    wheel : str or None
        The wheel whose irregularity is subtracted from the elongation (contact
        springs only).
    """

    name: str
    g: np.ndarray
    k: float
    c: float
    wheel: str | None = None


def _unit(*terms: tuple[str, float]) -> np.ndarray:
    g = np.zeros(N_DOF)
    for name, coeff in terms:
        g[dof(name)] += coeff
    return g


def elements(params: BogieParameters, damper: DamperState) -> list[Element]:
    """All elastic and viscous elements of the model.

    Parameters
    ----------
    params : BogieParameters
        Physical parameters (SI).
    damper : DamperState
        Damping and spring fractions of the four corners.

    Returns
    -------
    list of Element
        Four suspensions, four contacts, four track supports.
    """
    p = params
    out = []
    damp, stiff = damper.damping_dict(), damper.stiffness_dict()
    for corner in CORNERS:
        j, s_j, y = corner[0], wheelset_sign(corner), side_sign(corner)
        # Frame point above the corner minus the wheelset point below it (both at +/-b).
        g_susp = _unit(
            ("z_b", 1.0), ("theta_b", s_j * p.a_b), ("phi_b", y * p.b),
            (f"z_w{j}", -1.0), (f"phi_w{j}", -y * p.b),
        )
        out.append(Element(f"suspension {corner}", g_susp, p.k_b * stiff[corner],
                           p.c_b * damp[corner]))
        # Wheel at the contact point (+/-e) minus the rail top under it.
        g_contact = _unit((f"z_w{j}", 1.0), (f"phi_w{j}", y * p.e), (f"z_r{corner}", -1.0))
        out.append(Element(f"contact {corner}", g_contact, p.k_H, 0.0, wheel=corner))
        out.append(Element(f"track {corner}", _unit((f"z_r{corner}", 1.0)),
                           p.track_factor * p.k_r, p.track_factor * p.c_r))
    return out


@dataclass(frozen=True)
class ModelMatrices:
    """Second-order model ``M qddot + C qdot + K q = B_u u`` over ``DOFS``.

    Attributes
    ----------
    M, C, K : ndarray, shape (11, 11)
        Mass [kg, kg m^2], damping [N s/m] and stiffness [N/m] matrices.
    B_u : ndarray, shape (11, 4)
        Input matrix of the irregularity under each wheel (``CORNERS`` order) [N/m].
    gravity : ndarray, shape (11,)
        Generalised gravity load [N] (for statics; the dynamic model is written
        about the static equilibrium).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    B_u: np.ndarray
    gravity: np.ndarray

    @property
    def B_wheelset(self) -> np.ndarray:
        """Input matrix when both rails of a wheelset carry one irregularity, (11, 2)."""
        return np.column_stack([self.B_u[:, 0] + self.B_u[:, 1], self.B_u[:, 2] + self.B_u[:, 3]])


def assemble(params: BogieParameters | None = None, damper: DamperState | None = None
             ) -> ModelMatrices:
    """Assemble M, C, K and the input matrix from the energy expressions.

    Parameters
    ----------
    params : BogieParameters, optional
        Defaults to Table 1 of the paper.
    damper : DamperState, optional
        Defaults to a healthy bogie (all corners at ``c_b``, ``k_b``).

    Returns
    -------
    ModelMatrices
    """
    p = params or BogieParameters()
    d = damper or DamperState()
    masses = {
        "z_b": p.m_b, "theta_b": p.J_btheta, "phi_b": p.J_bphi,
        "z_w1": p.m_w, "phi_w1": p.J_w, "z_w2": p.m_w, "phi_w2": p.J_w,
        **{f"z_r{c}": p.m_r for c in CORNERS},
    }
    M = np.diag([masses[name] for name in DOFS])
    K = np.zeros((N_DOF, N_DOF))
    C = np.zeros((N_DOF, N_DOF))
    B_u = np.zeros((N_DOF, len(CORNERS)))
    for el in elements(p, d):
        outer = np.outer(el.g, el.g)
        K += el.k * outer
        C += el.c * outer
        if el.wheel is not None:
            B_u[:, CORNERS.index(el.wheel)] = el.k * el.g
    weights = np.array([masses[n] if n.startswith("z_") else 0.0 for n in DOFS])
    return ModelMatrices(M=M, C=C, K=K, B_u=B_u, gravity=-STANDARD_GRAVITY * weights)


def point_vectors(params: BogieParameters | None = None) -> np.ndarray:
    """Kinematic vectors of the reference points: ``z_P = h_P . q``.

    Parameters
    ----------
    params : BogieParameters, optional
        Geometry (``a_b``, ``b``); Table 1 by default.

    Returns
    -------
    ndarray, shape (5, 11)
        One row per point of ``POINTS`` (B, B11, B12, B21, B22).
    """
    p = params or BogieParameters()
    return np.array([_unit(*pt.kinematics(p.a_b, p.b).items()) for pt in POINT_TABLE])


def symmetric_projection() -> np.ndarray:
    """Map from the 8 coordinates of the 16-state model to the 11 of the full one.

    ``q = T q_sym`` with the roll coordinates set to zero; ``T' M T`` etc. give
    the paper's symmetric model (eq. 13-18), exact when the four corners are
    equal and both rails of each wheelset carry the same irregularity.

    Returns
    -------
    ndarray, shape (11, 8)
    """
    T = np.zeros((N_DOF, len(SYMMETRIC_DOFS)))
    for i, name in enumerate(SYMMETRIC_DOFS):
        T[dof(name), i] = 1.0
    return T
