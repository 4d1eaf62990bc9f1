"""Base-shift geometry of the static walk: the target stays inside the shrunk support triangle."""

import numpy as np

from pronghorn.planning.locomotion import _closest_in_triangle

TRI = np.array([[0.35, 0.25], [-0.35, 0.25], [-0.35, -0.25]])


def test_a_point_well_inside_is_kept():
    p = np.array([-0.2, 0.1])
    np.testing.assert_allclose(_closest_in_triangle(p, TRI, 0.04), p)


def test_a_point_outside_moves_to_the_margin():
    p = np.array([0.1, -0.2])  # outside, beyond the hypotenuse
    q = _closest_in_triangle(p, TRI, 0.04)
    # distance from q to the hypotenuse line (LF–RH diagonal here) is at least the margin
    a, b = TRI[0], TRI[2]
    d = abs((b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])) / np.linalg.norm(b - a)
    assert d >= 0.04 - 1e-9
    assert np.linalg.norm(q - p) < np.linalg.norm(TRI.mean(axis=0) - p)
