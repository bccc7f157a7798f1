"""A detour on a degenerate path (a cusp where the path doubles back onto itself) has no NaN and warns nothing."""

import warnings

import numpy as np
import pytest

from odin_cosim.control.detour import _defined_tangent
from odin_cosim.control.reference import ReferencePath


@pytest.mark.parametrize(
    "waypoints, center",
    [
        ([[0, 0, 0], [4, 0, 0], [0, 0, 0]], [4.0, 0.0, 0.0]),  # the obstacle on the cusp's waypoint
        ([[0, 0, 0], [4, 0, 0], [0, 0, 0]], [4.2, 0.0, 0.0]),  # just beyond it
    ],
)
def test_cusp_next_to_an_obstacle_gives_a_finite_detour_without_warnings(waypoints, center):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the old code: "RuntimeWarning: invalid value encountered in divide"
        path = ReferencePath(waypoints, 0.5, centers=[center], radii=[0.3])
        s = np.linspace(0.0, path.length, 801)
        offset = path.detour.offset(s)
    assert path.detour.bumps, "the obstacle on the path gets a bump"
    assert all(np.all(np.isfinite(n)) and np.isfinite(a) for _, _, a, n in path.detour.bumps)
    assert np.all(np.isfinite(offset))


def test_defined_tangent_takes_the_nearest_defined_one_and_the_x_axis_when_there_is_none():
    tan = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert _defined_tangent(tan, 0).tolist() == [1.0, 0.0, 0.0]
    assert _defined_tangent(tan, 1).tolist() == [1.0, 0.0, 0.0]
    assert _defined_tangent(tan, 2).tolist() == [0.0, 1.0, 0.0]
    assert _defined_tangent(np.zeros((3, 3)), 1).tolist() == [1.0, 0.0, 0.0]
