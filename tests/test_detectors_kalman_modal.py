"""The modal form's guard: a closed loop that cannot be diagonalised is refused."""

from __future__ import annotations

import numpy as np
import pytest

from damperwatch.detectors.kalman import FilterModel, steady_state_filter
from damperwatch.exceptions import ParameterError


def _model(F: np.ndarray) -> FilterModel:
    # An unmeasured state (H = 0): the gain is 0 and the closed loop is F itself.
    n = F.shape[0]
    return FilterModel(F=F, H=np.zeros((1, n)), Q=np.eye(n), R=np.eye(1), dt=0.01)


def test_defective_closed_loop_is_refused():
    """A Jordan block has one eigenvector: no modal form exists."""
    with pytest.raises(ParameterError, match="cannot be diagonalised"):
        steady_state_filter.__wrapped__(_model(np.array([[0.5, 1.0], [0.0, 0.5]])))


def test_distinct_eigenvalues_pass_and_keep_their_modes():
    """Two real modes, eigenvalues 0.5 and 0.3: kept, the gain and innovations zero."""
    filt = steady_state_filter.__wrapped__(_model(np.array([[0.5, 1.0], [0.0, 0.3]])))
    np.testing.assert_allclose(np.sort(filt.mu.real), [0.3, 0.5], rtol=1e-15)
    np.testing.assert_array_equal(filt.K, 0.0)
    y = np.ones((1, 5))
    np.testing.assert_array_equal(filt.innovations(y), y)  # nothing predicted
