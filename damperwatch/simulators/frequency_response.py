"""Frequency response from the track irregularity to the frame accelerations.

Computed from the second-order matrices, independently of the state space:
``Q(omega) = (K + i omega C - omega^2 M)^-1 B_u`` and the acceleration of
point P is ``-omega^2 h_P . Q``.  Time frequency omega [rad/s] and wavenumber
Omega [rad/m] are related by ``omega = V Omega`` in :func:`track_response` only.
"""

from __future__ import annotations

import numpy as np

from damperwatch.simulators.matrices import assemble, point_vectors
from damperwatch.simulators.parameters import BogieParameters, DamperState

__all__ = ["track_response", "wheel_response"]


def wheel_response(
    angular_frequency: np.ndarray,
    params: BogieParameters | None = None,
    damper: DamperState | None = None,
) -> np.ndarray:
    """Acceleration at the reference points per unit irregularity under each wheel.

    Parameters
    ----------
    angular_frequency : ndarray, shape (n,)
        omega [rad/s].
    params, damper : optional
        Model; defaults to the healthy Table 1 bogie.

    Returns
    -------
    ndarray, shape (n, 5, 4), complex
        ``H[f, point, wheel]`` [(m/s^2)/m], points in ``POINTS`` order, wheels in
        ``CORNERS`` order.
    """
    p = params or BogieParameters()
    mats = assemble(p, damper)
    w = np.atleast_1d(np.asarray(angular_frequency, dtype=float))
    Z = (mats.K[None] + 1j * w[:, None, None] * mats.C[None]
         - (w**2)[:, None, None] * mats.M[None])
    Q = np.linalg.solve(Z, np.broadcast_to(mats.B_u, (w.size, *mats.B_u.shape)))
    return -(w**2)[:, None, None] * (point_vectors(p)[None] @ Q)


def track_response(
    wavenumber: np.ndarray,
    speed: float,
    params: BogieParameters | None = None,
    damper: DamperState | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Response to the vertical level and to the cross-level at a running speed.

    Includes the trailing wheelset's delay ``2 a_b / V``.  The vertical level
    ``v`` lifts both rails; the cross-level ``c`` lifts rail 2 by ``c/2`` and
    lowers rail 1 by ``c/2``.

    Parameters
    ----------
    wavenumber : ndarray, shape (n,)
        Omega [rad/m].
    speed : float
        V [m/s].
    params, damper : optional

    Returns
    -------
    vertical, cross_level : ndarray, shape (n, 5), complex
        Acceleration at each point per unit amplitude [(m/s^2)/m].
    """
    p = params or BogieParameters()
    wavenumber = np.atleast_1d(np.asarray(wavenumber, dtype=float))
    H = wheel_response(speed * wavenumber, p, damper)  # the one spatial->temporal step
    delay = np.exp(-1j * wavenumber * 2 * p.a_b)
    per_wheel = np.stack([np.ones_like(delay), np.ones_like(delay), delay, delay], axis=1)
    side = np.array([-0.5, 0.5, -0.5, 0.5])
    vertical = np.einsum("fpw,fw->fp", H, per_wheel)
    cross = np.einsum("fpw,fw->fp", H, per_wheel * side)
    return vertical, cross
