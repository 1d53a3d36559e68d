"""The healthy bogie fitted at 27 centres of its common terms: the Kalman bank's grid.

The bank profiles the nuisance (each corner's damping and stiffness, the bogie's
c_b, k_b, m_b and J_btheta) by one linearisation about Table 1, then a second at the
bogie the first found (``relinearise``).  On the in-box false alarms of the four corners
(seeds 2795 and 2798; ``analysis/box_corner_false_alarms.py``) that profile found the
common terms far from the truth (c_b +10 % where the bogie had -7.8 %), and iterating the
recentring diverged; at the bogie's true terms the same records were clearly healthy.
A global search of the box does what a local one cannot: the bank is run at every
centre of ``GRID_CENTRES`` (c_b, k_b and m_b each at -7.5 %, 0 and +7.5 % of Table 1,
J_btheta at Table 1), each centre with its own track profile, and every hypothesis keeps
its best fit over the 27, the failed dampers as much as the healthy bogie.  Two more
passes then refine J_btheta at the healthy bogie's best centre (``GRID_REFINE``: J_btheta
at -7.5 % and +7.5 % of Table 1 there): the beyond rows' false alarms on seed 2803 were
one bogie with J_btheta +9 %, where every centre has it at Table 1 (``analysis/grid_jb.py``;
adopted by the pre-declared test of ``analysis/output/grid_jb_protocol.md``, seeds
2806-2809).

It runs 29 bank passes: 6.3 s against 0.58 s warm for a 2 km record at 140 km/h and
500 Hz (``benchmarks/bench_detectors.py --only grid``, 10.9x; 9.4 against 0.85 s cold; one
grid centre is one bank pass, the default runs several), so it runs only where it can
change the decision: on a record whose default statistic lies in ``GRID_GATE``. Below it
the record is healthy by a wide margin; above it a damper has failed by a wide margin
(the grid moved the 0.8 faults probed by at most 0.04). The margin of a point set
decided this way is set on its pool under the same rule
(``point_margins.GRID_POINT_SET_MARGINS``; ``analysis/grid_jb.py``).
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["GRID_CENTRES", "GRID_GATE", "GRID_REFINE", "GRID_STEP", "in_grid_gate"]

#: Spacing of the grid's centres (relative change of c_b, k_b and m_b).
GRID_STEP = 0.075
#: Centres of the grid: relative changes of (c_b, k_b, m_b, J_btheta), shape (4,) each,
#: the model's bogie among them.
GRID_CENTRES: tuple[np.ndarray, ...] = tuple(
    np.array([a, b, c, 0.0]) for a, b, c in itertools.product((-GRID_STEP, 0.0, GRID_STEP),
                                                             repeat=3))
#: Steps added to the healthy bogie's best centre for the refining passes: relative
#: changes of (c_b, k_b, m_b, J_btheta), shape (4,) each (J_btheta only).
GRID_REFINE: tuple[np.ndarray, ...] = tuple(np.array([0.0, 0.0, 0.0, s])
                                            for s in (-GRID_STEP, GRID_STEP))
#: Default decision statistics (log-likelihood per sample) for which the grid runs:
#: (low, high], open below.
GRID_GATE: tuple[float, float] = (-0.02, 0.1)


def in_grid_gate(statistic: float) -> bool:
    """Whether a record's default decision statistic calls for the grid.

    Parameters
    ----------
    statistic : float
        The default bank's decision statistic (log-likelihood per sample).
    """
    low, high = GRID_GATE
    return bool(low < statistic <= high)
