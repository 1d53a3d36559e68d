"""The Kalman bank's fine track search (``track_search="fine"``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from damperwatch.detectors.kalman import KalmanDetector
from damperwatch.detectors.point_settings import AXLE_PAIR_SETTINGS, DEFAULT_POINT_SETTINGS
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import TrackSettings, simulate

#: The record's cross-level sigma over 3-25 m [m]: 0.32 of the level's, between the
#: grid's ratios 0.2 and 0.5 (``CROSS_LEVEL_RATIOS``).
CROSS_LEVEL = 0.45e-3
SIGMA = 1.4e-3
NOISE = 0.02


@pytest.fixture(scope="module")
def record():
    track = TrackSettings(length=1500.0, synthesis="gaussian", sigma=SIGMA,
                          cross_level_sigma=CROSS_LEVEL)
    rec = simulate(100.0, None, track=track, fs=100.0, seed=11)
    rng = np.random.default_rng(5)
    noisy = rec.accelerations + rng.normal(0.0, NOISE, rec.accelerations.shape)
    return dataclasses.replace(rec, accelerations=noisy)


def _track(record, search: str) -> np.ndarray:
    det = KalmanDetector(points=("B21", "B22"), margin=0.0, track_search=search,
                         relinearise=False, fault_tracks=False).fit(None)
    return det._scan([record]).track[0]


def test_the_fine_search_finds_a_cross_level_between_the_grid_steps(record):
    grid, fine = _track(record, "grid"), _track(record, "fine")
    # Both rails' records at the model's sigma: the fitted cross-level sigma is the
    # record's.  The grid can only give 0.28 or 0.7 mm.
    assert min(abs(grid[1] - r * SIGMA) for r in (0.2, 0.5)) < 1e-12
    assert abs(fine[1] - CROSS_LEVEL) < 0.2 * CROSS_LEVEL
    assert abs(fine[1] - CROSS_LEVEL) < abs(grid[1] - CROSS_LEVEL)
    # The sensor noise closer to the record's than the grid's (its steps are factors of
    # 2), and the delay of the exact speed within 1 %.
    assert abs(fine[2] - NOISE) < abs(grid[2] - NOISE)
    assert abs(fine[0] - 1.0) < 0.01


def test_every_installed_setting_keeps_the_grid():
    assert DEFAULT_POINT_SETTINGS["track_search"] == "grid"
    assert AXLE_PAIR_SETTINGS["track_search"] == "grid"


def test_an_unknown_track_search_is_refused():
    with pytest.raises(ParameterError, match="track_search"):
        KalmanDetector(points=("B21", "B22"), track_search="exhaustive").fit(None)
