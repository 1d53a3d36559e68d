"""Shared pieces of the detector interface."""

import pickle

import pytest

from damperwatch.detectors.base import DamperDetector, check_points
from damperwatch.exceptions import ParameterError


@pytest.mark.parametrize("points", [(), ("B11", "B11"), ("B11", "B33")])
def test_bad_points_are_refused(points):
    with pytest.raises(ParameterError, match="distinct names"):
        check_points(points)


def test_valid_points_come_back_as_a_tuple():
    assert check_points(["B21", "B22"]) == ("B21", "B22")


class _Scratchy(DamperDetector):
    _scratch = ("_cache",)

    def __init__(self, threshold=0.5):
        self.threshold = threshold


def test_scratch_is_left_out_of_the_saved_state():
    det = _Scratchy()
    det._cache = list(range(10))
    det.fitted_ = True
    state = pickle.loads(pickle.dumps(det)).__dict__
    assert "_cache" not in state
    assert state["fitted_"] is True
