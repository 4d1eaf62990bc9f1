"""Base-shift geometry of the static walk: the target stays inside the shrunk support triangle.

The C++ ``closest_in_triangle`` (the planner's per-tick path) is checked against its
geometric promises and against a plain-float Python re-derivation.
"""

import math

import numpy as np
import pytest

from pronghorn import _core

TRI = np.array([[0.35, 0.25], [-0.35, 0.25], [-0.35, -0.25]])


def closest(p, tri, margin):
    return _core.closest_in_triangle(np.asarray(p, dtype=float), np.asarray(tri, dtype=float), margin)[0]


def reference_closest(p, tri, margin):
    """Shrink about the incentre by (r − margin)/r (every edge moves in by the margin), then project."""
    (ax, ay), (bx, by), (cx, cy) = tri
    px, py = p
    la, lb, lc = math.hypot(bx - cx, by - cy), math.hypot(cx - ax, cy - ay), math.hypot(ax - bx, ay - by)
    per = la + lb + lc
    ix, iy = (la * ax + lb * bx + lc * cx) / per, (la * ay + lb * by + lc * cy) / per
    r_in = abs((bx - ax) * (cy - ay) - (by - ay) * (cx - ax)) / per
    k = max(r_in - margin, 0.0) / r_in
    t = [(ix + k * (x - ix), iy + k * (y - iy)) for x, y in tri]
    signs = [
        (t[(i + 1) % 3][0] - t[i][0]) * (py - t[i][1]) - (t[(i + 1) % 3][1] - t[i][1]) * (px - t[i][0])
        for i in range(3)
    ]
    if all(s >= 0 for s in signs) or all(s <= 0 for s in signs):
        return np.array([px, py]), True
    best, best_d = None, math.inf
    for i in range(3):
        (x0, y0), (x1, y1) = t[i], t[(i + 1) % 3]
        ex, ey = x1 - x0, y1 - y0
        u = min(max(((px - x0) * ex + (py - y0) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        d = math.hypot(px - x0 - u * ex, py - y0 - u * ey)
        if d < best_d:
            best, best_d = np.array([x0 + u * ex, y0 + u * ey]), d
    return best, False


def test_a_point_well_inside_is_kept():
    p = np.array([-0.2, 0.1])
    q, inside = _core.closest_in_triangle(p, TRI, 0.04)
    assert inside
    np.testing.assert_allclose(q, p)


def test_a_point_outside_moves_to_the_margin():
    p = np.array([0.1, -0.2])  # outside, beyond the hypotenuse
    q = closest(p, TRI, 0.04)
    # distance from q to the hypotenuse line (LF–RH diagonal here) is at least the margin
    a, b = TRI[0], TRI[2]
    d = abs((b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])) / np.linalg.norm(b - a)
    assert d >= 0.04 - 1e-9
    assert np.linalg.norm(q - p) < np.linalg.norm(TRI.mean(axis=0) - p)


@pytest.mark.parametrize("seed", range(5))
def test_matches_the_reference_on_random_triangles(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        tri = rng.uniform(-0.5, 0.5, (3, 2))
        (ux, uy), (wx, wy) = tri[1] - tri[0], tri[2] - tri[0]
        if abs(ux * wy - uy * wx) < 1e-3:
            continue  # degenerate
        p = rng.uniform(-0.7, 0.7, 2)
        margin = rng.uniform(0.0, 0.06)
        q, inside = _core.closest_in_triangle(p, tri, margin)
        q_ref, inside_ref = reference_closest(p, tri, margin)
        assert inside == inside_ref
        np.testing.assert_allclose(q, q_ref, atol=1e-12)
