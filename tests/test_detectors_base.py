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


@pytest.mark.parametrize("value", [float("nan"), -1.0, True, "1"])
def test_model_based_parameter_checks_name_the_parameter(value):
    from damperwatch.detectors.model_based import check_fraction, check_positive

    with pytest.raises(ParameterError, match="sigma"):
        check_positive("sigma", value, "m")
    with pytest.raises(ParameterError, match="tolerance"):
        check_fraction("tolerance", value)


def test_both_model_based_detectors_share_the_base():
    from damperwatch.detectors.kalman import KalmanDetector
    from damperwatch.detectors.model_based import ModelBasedDetector
    from damperwatch.detectors.rms import RMSDetector

    for cls in (KalmanDetector, RMSDetector):
        assert issubclass(cls, ModelBasedDetector)
        with pytest.raises(ParameterError, match="false_alarm_rate"):
            cls(false_alarm_rate=1.5).fit()
        with pytest.raises(ParameterError, match="mismatch"):
            cls(mismatch=-0.1).fit()
