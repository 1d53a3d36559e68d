"""Simulated histories: one bogie, off the model, run after run on varying track.

A vehicle is drawn once (its seed): the bogie's m_b, J_btheta, J_bphi, m_w,
k_b, c_b, k_r, c_r, k_H each within ``mismatch`` of Table 1, and each corner's
damper and spring within ``tolerance`` of the bogie's own c_b and k_b.  These
stay fixed from run to run, as on a real vehicle.  Each run draws its speed
(uniform in ``speeds``), the track's vertical sigma (1.0-2.5 mm, Gaussian
synthesis) and cross-level sigma (0.5-1.0 mm), the track and the white
sensor noise.  A failed damper keeps ``level`` of its own healthy damping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.records import Record
from damperwatch.simulators import CORNERS, BogieParameters, DamperState, TrackSettings, simulate

__all__ = ["MISMATCHED", "SENSOR_NOISE", "SimulatedVehicle", "simulated_vehicle", "vehicle_run"]

#: Bogie parameters drawn off the model per vehicle.
MISMATCHED = ("m_b", "J_btheta", "J_bphi", "m_w", "k_b", "c_b", "k_r", "c_r", "k_H")
#: White sensor noise per channel [m/s^2].
SENSOR_NOISE = 0.03


@dataclass(frozen=True)
class SimulatedVehicle:
    """A bogie as built: its parameters and each corner's tolerance.

    Attributes
    ----------
    params : BogieParameters
        The bogie's physical parameters.
    damping, stiffness : dict of str to float
        Each corner's damper and spring as fractions of the bogie's c_b and k_b.
    """

    params: BogieParameters
    damping: dict
    stiffness: dict


def simulated_vehicle(seed: int, mismatch: float = 0.05, tolerance: float = 0.05
                      ) -> SimulatedVehicle:
    """Draw a vehicle.

    Parameters
    ----------
    seed : int
        Seed of the draw.
    mismatch : float
        Half-width of each of ``MISMATCHED`` off Table 1 (fraction).
    tolerance : float
        Half-width of each corner's damper and spring off the bogie's own (fraction).

    Returns
    -------
    SimulatedVehicle
    """
    rng = np.random.default_rng([seed, 101])
    nominal = BogieParameters()
    params = nominal.with_changes(**{
        name: getattr(nominal, name) * float(rng.uniform(1 - mismatch, 1 + mismatch))
        for name in MISMATCHED})
    damping = {c: float(rng.uniform(1 - tolerance, 1 + tolerance)) for c in CORNERS}
    stiffness = {c: float(rng.uniform(1 - tolerance, 1 + tolerance)) for c in CORNERS}
    return SimulatedVehicle(params, damping, stiffness)


def vehicle_run(vehicle: SimulatedVehicle, seed: int, damper: str | None = None,
                level: float = 1.0, length: float = 1000.0,
                speeds: tuple[float, float] = (60.0, 160.0), fs: float = 500.0) -> Record:
    """One run of ``vehicle`` (all random choices of the run from ``seed``).

    Parameters
    ----------
    vehicle : SimulatedVehicle
        The bogie.
    seed : int
        Seed of the run.
    damper : str, optional
        Corner whose damper has lost damping.
    level : float
        Its remaining fraction of its own healthy damping.
    length : float
        Track length [m].
    speeds : (float, float)
        Speed range [km/h]; equal ends fix the speed.
    fs : float
        Sampling rate [Hz].

    Returns
    -------
    Record
        Accelerations at the five points [m/s^2] with sensor noise; metadata
        ``label`` ("none" or the damper) and ``level``.
    """
    rng = np.random.default_rng(seed)
    speed = float(rng.uniform(*speeds))
    sigma = float(rng.uniform(1.0e-3, 2.5e-3))
    cross = float(rng.uniform(0.5e-3, 1.0e-3))
    damping = dict(vehicle.damping)
    if damper is not None:
        damping[damper] = level * damping[damper]
    state = DamperState(damping, dict(vehicle.stiffness), allow_above_one=True)
    track = TrackSettings(length=length, sigma=sigma, synthesis="gaussian",
                          cross_level_sigma=cross)
    rec = simulate(speed, state, vehicle.params, track=track, seed=int(rng.integers(2**31)),
                   fs=fs)
    noisy = rec.accelerations + SENSOR_NOISE * rng.standard_normal(rec.accelerations.shape)
    meta = dict(rec.metadata, label=damper or "none", level=level if damper else 1.0,
                sigma=sigma, cross_level_sigma=cross)
    return Record(noisy, rec.fs, rec.channels, rec.speed_kmh, rec.analysis_start, meta)
