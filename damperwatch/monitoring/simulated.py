"""Simulated histories: one bogie, off the model, run after run on varying track.

A vehicle is drawn once (its seed): the bogie's m_b, J_btheta, J_bphi, m_w,
k_b, c_b, k_r, c_r, k_H each within ``mismatch`` of Table 1, and each corner's
damper and spring within ``tolerance`` of the bogie's own c_b and k_b.  These
stay fixed from run to run, as on a real vehicle.  Each run draws its speed
(uniform in ``speeds``), the track's vertical sigma (1.0-2.5 mm, Gaussian
synthesis) and cross-level sigma (0.5-1.0 mm), the track and the white
sensor noise.  A failed damper keeps ``level`` of its own healthy damping.

:func:`hard_vehicle` and :func:`hard_run` are the same under issue 8's hard
conditions (:mod:`damperwatch.datasets.conditions`, one definition): the vehicle
is one draw of that family's bogie (every parameter within +/-10 %, J_w +/-30 %,
the track on k_r or 2 k_r, each corner within +/-5 %), and each run draws that
family's track, cross-level (none in a quarter of the runs), noise and logged
speed (+/-3 % off the true one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.datasets.conditions import hard_conditions_spec
from damperwatch.datasets.generate import sensor_noise_std
from damperwatch.datasets.labels import record_draws
from damperwatch.records import Record
from damperwatch.simulators import CORNERS, BogieParameters, DamperState, TrackSettings, simulate

__all__ = ["MISMATCHED", "SENSOR_NOISE", "SimulatedVehicle", "hard_run", "hard_vehicle",
           "simulated_vehicle", "vehicle_run"]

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

    def state(self, damper: str | None = None, level: float = 1.0) -> DamperState:
        """The corners' dampers and springs, one damper having lost damping.

        Parameters
        ----------
        damper : str, optional
            Corner whose damper has lost damping (None: all healthy).
        level : float
            Its remaining fraction of its own healthy damping.

        Returns
        -------
        DamperState
        """
        damping = dict(self.damping)
        if damper is not None:
            damping[damper] = level * damping[damper]
        return DamperState(damping, dict(self.stiffness), allow_above_one=True)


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
    state = vehicle.state(damper, level)
    track = TrackSettings(length=length, sigma=sigma, synthesis="gaussian",
                          cross_level_sigma=cross)
    rec = simulate(speed, state, vehicle.params, track=track, seed=int(rng.integers(2**31)),
                   fs=fs)
    noisy = rec.accelerations + SENSOR_NOISE * rng.standard_normal(rec.accelerations.shape)
    meta = dict(rec.metadata, label=damper or "none", level=level if damper else 1.0,
                sigma=sigma, cross_level_sigma=cross)
    return Record(noisy, rec.fs, rec.channels, rec.speed_kmh, rec.analysis_start, meta)


def hard_vehicle(seed: int, **changes) -> SimulatedVehicle:
    """Draw a vehicle from the hard conditions' bogie family (fixed from run to run).

    Parameters
    ----------
    seed : int
        Seed of the draw.
    **changes
        ``DatasetSpec`` fields that change the family, e.g.
        ``parameter_perturbation=0.15`` for a vehicle beyond it.

    Returns
    -------
    SimulatedVehicle
        The bogie and its corners of the first healthy record of
        ``hard_conditions_spec(seed=seed, **changes)``.
    """
    draws = record_draws(hard_conditions_spec(**{**changes, "healthy": True, "realisations": 1,
                                                 "seed": seed}), 0)
    labels = draws["labels"]
    return SimulatedVehicle(draws["params"],
                            {c: float(labels[f"damping_{c}"]) for c in CORNERS},
                            {c: float(labels[f"spring_{c}"]) for c in CORNERS})


def hard_run(vehicle: SimulatedVehicle, seed: int, damper: str | None = None,
             level: float = 1.0, length: float = 1000.0, fs: float = 500.0,
             **changes) -> Record:
    """One run of ``vehicle`` under the hard conditions (its random choices from ``seed``).

    Parameters
    ----------
    vehicle : SimulatedVehicle
        The bogie (:func:`hard_vehicle`).
    seed : int
        Seed of the run: its speed (60-160 km/h), track, cross-level, noise and
        logged speed are those of the first healthy record of
        ``hard_conditions_spec(seed=seed)``.
    damper : str, optional
        Corner whose damper has lost damping.
    level : float
        Its remaining fraction of its own healthy damping.
    length : float
        Track length [m].
    fs : float
        Sampling rate [Hz].
    **changes
        ``DatasetSpec`` fields that change the run's conditions, e.g.
        ``speed_error=0.05`` for a logged speed up to 5 % off.

    Returns
    -------
    Record
        Accelerations at the five points [m/s^2] with the family's sensor noise
        (0.02 m/s^2 plus 2 % of each channel's RMS); ``speed_kmh`` is the logged
        speed; metadata ``label``, ``level``, ``true_speed_kmh``, ``sigma``,
        ``cross_level_sigma``.
    """
    spec = hard_conditions_spec(**{**changes, "healthy": True, "realisations": 1, "seed": seed,
                                   "length": length, "fs": fs})
    draws = record_draws(spec, 0)
    labels = draws["labels"]
    state = vehicle.state(damper, level)
    rec = simulate(labels["true_speed_kmh"], state, vehicle.params,
                   track=draws["track"], seed=draws["track_seed"], fs=fs)
    rng = np.random.default_rng([seed, 103])
    noisy = rec.accelerations + sensor_noise_std(spec, rec)[:, None] * rng.standard_normal(
        rec.accelerations.shape)
    meta = dict(rec.metadata, label=damper or "none", level=level if damper else 1.0,
                true_speed_kmh=labels["true_speed_kmh"], sigma=labels["sigma"],
                cross_level_sigma=labels["cross_level"])
    return Record(noisy, rec.fs, rec.channels, labels["speed_kmh"], rec.analysis_start, meta)
