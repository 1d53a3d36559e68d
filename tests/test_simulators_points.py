"""The table of reference points: names, output rows and kinematics from one place."""

import numpy as np
import pytest

from damperwatch.simulators.dofs import DOFS, POINT_TABLE, POINTS, point, point_index
from damperwatch.simulators.matrices import point_vectors
from damperwatch.simulators.parameters import BogieParameters


def test_points_and_rows_follow_the_table():
    assert POINTS == ("B", "B11", "B12", "B21", "B22")  # the paper's order (Fig. 1)
    assert [point_index(p) for p in POINTS] == list(range(5))
    with pytest.raises(KeyError, match="B33"):
        point_index("B33")


@pytest.mark.parametrize("name, s_j, y_k", [("B", 0, 0), ("B11", 1, -1), ("B12", 1, 1),
                                            ("B21", -1, -1), ("B22", -1, 1)])
def test_kinematics_are_eq_23_24(name, s_j, y_k):
    # Paper eq. (23)-(24): z_P = z_b + s_j a_b theta_b + y_k b phi_b, leading end s = +1,
    # side 1 at -b (docs/conventions.md).
    p = BogieParameters()
    row = point_vectors(p)[point_index(name)]
    expected = np.zeros(len(DOFS))
    expected[DOFS.index("z_b")] = 1.0
    expected[DOFS.index("theta_b")] = s_j * p.a_b
    expected[DOFS.index("phi_b")] = y_k * p.b
    np.testing.assert_array_equal(row, expected)
    assert (point(name).longitudinal, point(name).lateral) == (s_j, y_k)


def test_figures_and_csv_derive_their_points_from_the_table():
    from damperwatch.datasets import csvio
    from damperwatch.experiments.plotting import POINT_COLOURS, POINT_STYLES

    assert tuple(POINT_COLOURS) == tuple(POINT_STYLES) == POINTS
    assert len(set(POINT_COLOURS.values())) == len(POINT_TABLE)
    assert csvio._POINTS == POINTS
