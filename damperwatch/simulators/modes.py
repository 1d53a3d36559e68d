"""Modal analysis: natural and damped frequencies, damping ratios and mode labels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from damperwatch.simulators.dofs import DOFS, N_DOF
from damperwatch.simulators.parameters import BogieParameters, DamperState
from damperwatch.simulators.state_space import state_space

__all__ = ["MODE_GROUPS", "Mode", "format_modes", "modes"]

#: DOF groups used to label a mode by where its kinetic energy sits.
MODE_GROUPS: dict[str, tuple[str, ...]] = {
    "frame bounce": ("z_b",),
    "frame pitch": ("theta_b",),
    "frame roll": ("phi_b",),
    "wheelset bounce": ("z_w1", "z_w2"),
    "wheelset roll": ("phi_w1", "phi_w2"),
    "rail": ("z_r11", "z_r12", "z_r21", "z_r22"),
}


@dataclass(frozen=True)
class Mode:
    """One vibration mode (a complex-conjugate pair of eigenvalues, or a real one).

    Attributes
    ----------
    label : str
        Group holding most of the mode's kinetic energy (see ``MODE_GROUPS``).
    natural_frequency : float
        ``|lambda| / 2 pi`` [Hz].
    damped_frequency : float
        ``Im(lambda) / 2 pi`` [Hz]; 0 for an overdamped (real) mode.
    damping_ratio : float
        ``-Re(lambda) / |lambda|`` [-].
    eigenvalue : complex
        [rad/s].
    energy : dict of str to float
        Share of the kinetic energy per group (sums to 1).
    shape : ndarray, shape (11,), complex
        Displacement mode shape over ``DOFS``, largest entry 1.
    """

    label: str
    natural_frequency: float
    damped_frequency: float
    damping_ratio: float
    eigenvalue: complex
    energy: dict
    shape: np.ndarray


def modes(params: BogieParameters | None = None, damper: DamperState | None = None
          ) -> list[Mode]:
    """All modes of the 22-state model, sorted by natural frequency.

    Parameters
    ----------
    params : BogieParameters, optional
    damper : DamperState, optional

    Returns
    -------
    list of Mode
        11 entries for an underdamped system (one per conjugate pair).
    """
    model = state_space(params, damper)
    masses = np.diag(model.matrices.M)
    values, vectors = np.linalg.eig(model.A)
    out = []
    for lam, vec in zip(values, vectors.T):
        if lam.imag < 0:
            continue
        shape = vec[:N_DOF]
        kinetic = masses * np.abs(lam * shape) ** 2
        kinetic = kinetic / kinetic.sum()
        by_name = dict(zip(DOFS, kinetic))
        energy = {g: float(sum(by_name[d] for d in dofs)) for g, dofs in MODE_GROUPS.items()}
        shape = shape / shape[np.argmax(np.abs(shape))]
        out.append(Mode(
            label=max(energy, key=energy.get),
            natural_frequency=float(abs(lam) / (2 * np.pi)),
            damped_frequency=float(lam.imag / (2 * np.pi)),
            damping_ratio=float(-lam.real / abs(lam)),
            eigenvalue=complex(lam),
            energy=energy,
            shape=shape,
        ))
    return sorted(out, key=lambda m: m.natural_frequency)


def format_modes(mode_list: list[Mode]) -> str:
    """The modal table as aligned text (one line per mode).

    Parameters
    ----------
    mode_list : list of Mode
        As returned by :func:`modes`.
    """
    lines = [f"{'mode':<16} {'f_n [Hz]':>10} {'f_d [Hz]':>10} {'zeta [-]':>9}  energy share"]
    for m in mode_list:
        share = ", ".join(f"{g} {v:.0%}" for g, v in
                          sorted(m.energy.items(), key=lambda kv: -kv[1]) if v >= 0.05)
        lines.append(f"{m.label:<16} {m.natural_frequency:>10.3f} {m.damped_frequency:>10.3f} "
                     f"{m.damping_ratio:>9.4f}  {share}")
    return "\n".join(lines)
