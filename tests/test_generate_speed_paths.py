"""The shortcuts of the generation speed work (issue 11) against the plain computation."""

from __future__ import annotations

import math

import numpy as np

from damperwatch.simulators.sinusoids import cosine_sum, cosine_sum_direct

K = np.linspace(2 * math.pi / 120, 2 * math.pi / 3, 300)  # the paper's wavenumbers [rad/m]


def test_cosine_sum_with_a_start_per_row_is_each_rows_own_sum():
    # Both wheelsets in one transform: row r starts at s0[r] on the common grid.
    rng = np.random.default_rng(11)
    coeffs = rng.standard_normal((4, K.size)) + 1j * rng.standard_normal((4, K.size))
    starts = np.array([0.0, 0.0, -2.5, -2.5])
    got = cosine_sum(coeffs, K, starts, 0.05, 5000)
    for r, s0 in enumerate(starts):
        alone = cosine_sum(coeffs[r], K, s0, 0.05, 5000)[0]
        np.testing.assert_array_equal(got[r], alone)  # the same arithmetic, row by row
        ref = cosine_sum_direct(coeffs[r], K, s0, 0.05, 5000)[0]
        assert np.max(np.abs(got[r] - ref)) < 1e-10 * np.sqrt(np.mean(ref**2))
