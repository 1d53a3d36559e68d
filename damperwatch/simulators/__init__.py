"""The bogie-track model: parameters -> matrices -> state space -> track -> simulation.

Modules, in the order the data flows:

``parameters``          physical parameters and the damper state
``dofs``                the named map of degrees of freedom, corners, points
``matrices``            M, C, K and the input matrix, from energy
``state_space``         22-state form and its exact discretisation
``track``               ORE B176 spectrum, UIC 518 quality, synthesis
``frequency_response``  irregularity -> acceleration, closed form
``modes``               natural frequencies, damping ratios, labels
``simulate``            time-domain records and closed-form RMS
"""

from damperwatch.simulators.dofs import CORNERS, DOFS, POINTS
from damperwatch.simulators.frequency_response import track_response, wheel_response
from damperwatch.simulators.matrices import assemble
from damperwatch.simulators.modes import modes
from damperwatch.simulators.parameters import BogieParameters, DamperState
from damperwatch.simulators.simulate import (
    DEFAULT_FS,
    expected_rms,
    lead_in_time,
    simulate,
    steady_state,
    steady_state_rms,
)
from damperwatch.simulators.state_space import discretise, state_space
from damperwatch.simulators.track import TrackProfile, TrackSettings, synthesise

__all__ = [
    "CORNERS",
    "DEFAULT_FS",
    "DOFS",
    "POINTS",
    "BogieParameters",
    "DamperState",
    "TrackProfile",
    "TrackSettings",
    "assemble",
    "discretise",
    "expected_rms",
    "lead_in_time",
    "modes",
    "simulate",
    "state_space",
    "steady_state",
    "steady_state_rms",
    "synthesise",
    "track_response",
    "wheel_response",
]
