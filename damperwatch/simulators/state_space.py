"""First-order state-space form and its exact discretisation.

States ``x = [q, qdot]`` (22 = 2 x 11, ``DOFS`` order), inputs ``u`` the
irregularity under each wheel (4, ``CORNERS`` order) [m], outputs the vertical
acceleration at the reference points (5, ``POINTS`` order) [m/s^2]:

    xdot = A x + B u,    y = C x + D u.

The discretisation is exact for an input that is a cubic polynomial over each
step (Hermite interpolation of the input and its time derivative, both known
analytically for the synthesised track).  It is computed once with one matrix
exponential of an enlarged matrix, like ``scipy.signal.lsim`` does for a
first-order hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.exceptions import ParameterError
from damperwatch.simulators.dofs import CORNERS, DOFS, N_DOF, POINTS
from damperwatch.simulators.matrices import ModelMatrices, assemble, point_vectors
from damperwatch.simulators.parameters import BogieParameters, DamperState

__all__ = ["CubicHoldModel", "StateSpace", "discretise", "state_space"]


@dataclass(frozen=True)
class StateSpace:
    """Continuous-time model ``xdot = A x + B u, y = C x + D u``.

    Attributes
    ----------
    A : ndarray, shape (22, 22)
    B : ndarray, shape (22, 4)
        Input: irregularity under wheels 11, 12, 21, 22 [m].
    C : ndarray, shape (5, 22)
        Output: vertical acceleration at B, B11, B12, B21, B22 [m/s^2].
    D : ndarray, shape (5, 4)
    matrices : ModelMatrices
        The second-order matrices the state space was built from.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    matrices: ModelMatrices

    state_names = tuple(DOFS) + tuple(f"d{n}/dt" for n in DOFS)
    input_names = tuple(f"eta_{c}" for c in CORNERS)
    output_names = POINTS

    def to_scipy(self):
        """The same model as a :class:`scipy.signal.StateSpace`."""
        import scipy.signal

        return scipy.signal.StateSpace(self.A, self.B, self.C, self.D)


def state_space(params: BogieParameters | None = None, damper: DamperState | None = None
                ) -> StateSpace:
    """Build the 22-state model for a damper state.

    Parameters
    ----------
    params : BogieParameters, optional
        Defaults to Table 1 of the paper.
    damper : DamperState, optional
        Defaults to a healthy bogie.

    Returns
    -------
    StateSpace
    """
    p = params or BogieParameters()
    mats = assemble(p, damper)
    Minv = np.diag(1.0 / np.diag(mats.M))  # M is diagonal: the coordinates are absolute
    A = np.block([
        [np.zeros((N_DOF, N_DOF)), np.eye(N_DOF)],
        [-Minv @ mats.K, -Minv @ mats.C],
    ])
    B = np.vstack([np.zeros((N_DOF, len(CORNERS))), Minv @ mats.B_u])
    H = point_vectors(p)
    # Acceleration of each point is H qddot, with qddot from the equations of motion.
    C = np.hstack([H @ (-Minv @ mats.K), H @ (-Minv @ mats.C)])
    D = H @ Minv @ mats.B_u
    return StateSpace(A=A, B=B, C=C, D=D, matrices=mats)


@dataclass(frozen=True)
class CubicHoldModel:
    """Discrete model, exact for an input that is a cubic over each step.

    ``x[n+1] = Phi x[n] + G0 u[n] + G1 u[n+1] + H0 dt udot[n] + H1 dt udot[n+1]``

    Attributes
    ----------
    dt : float
        Step [s].
    Phi : ndarray, shape (22, 22)
    G0, G1, H0, H1 : ndarray, shape (22, 4)
    """

    dt: float
    Phi: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    H0: np.ndarray
    H1: np.ndarray


def discretise(model: StateSpace, dt: float) -> CubicHoldModel:
    """Discretise exactly for a piecewise-cubic (Hermite) input.

    Over one step with ``tau = t / dt`` in [0, 1], the input is
    ``u(tau) = sum_k beta_k tau^k / k!``.  The enlarged system
    ``d/dtau [x, w0, w1, w2, w3] = [[dt A, dt B, 0, 0, 0], [0, 0, I, 0, 0], ...]``
    with ``w0 = u`` has the transition ``expm(F)`` whose first block row is
    ``[Phi, E0, E1, E2, E3]``, so ``x(1) = Phi x(0) + sum_k E_k beta_k``.  The
    Hermite coefficients then map onto ``u[n], u[n+1], dt udot[n], dt udot[n+1]``.

    Parameters
    ----------
    model : StateSpace
    dt : float
        Step [s], > 0.

    Returns
    -------
    CubicHoldModel
    """
    if not dt > 0:
        raise ParameterError(f"time step dt must be > 0 s, got {dt!r}")
    n, m = model.B.shape
    F = np.zeros((n + 4 * m, n + 4 * m))
    F[:n, :n] = dt * model.A
    F[:n, n:n + m] = dt * model.B
    for k in range(3):
        F[n + k * m:n + (k + 1) * m, n + (k + 1) * m:n + (k + 2) * m] = np.eye(m)
    import scipy.linalg  # here only: importing it costs more than a dataset record

    E = scipy.linalg.expm(F)[:n]
    Phi = E[:, :n]
    E0, E1, E2, E3 = (E[:, n + k * m:n + (k + 1) * m] for k in range(4))
    # beta = [p0, p1, 2 p2, 6 p3] of the Hermite cubic p(tau) = p0 + p1 tau + p2 tau^2 + p3 tau^3.
    return CubicHoldModel(
        dt=dt,
        Phi=Phi,
        G0=E0 - 6 * E2 + 12 * E3,
        G1=6 * E2 - 12 * E3,
        H0=E1 - 4 * E2 + 6 * E3,
        H1=-2 * E2 + 6 * E3,
    )
