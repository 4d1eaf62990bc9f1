"""LocomotionPlanner: a static walk's footholds keep off bends, and a foot by one takes its side's normal."""

import math

import numpy as np
import pytest

from pronghorn.estimation.terrain import TerrainEstimator
from pronghorn.planning import GAITS, footholds

CREST, CLEAR = 0.8, 0.06  # a 25° descent's crest [m]; the planner's clearance (ANYmal C) [m]
TAN = math.tan(math.radians(25.0))


def _ground(x, y):
    return np.array([x, y, -max(x - CREST, 0.0) * TAN])


def _walk_over_a_crest(planner, leg="LH"):
    """The hind foot on the deck; it and the fore foot of its side have stood on both sides."""
    planner.sched.gait = GAITS["static_walk"]()
    planner.terrain = TerrainEstimator()  # the stand's footholds (in the air here) forgotten
    y = float(planner.anchor[leg][1])
    for i, x in enumerate([0.5, 0.62, 0.7, 1.0, 1.15, 1.3]):
        planner.terrain.add_foothold(("LH", "LF")[i // 3], _ground(x, y))
    planner.anchor[leg] = _ground(0.62, y) + [0.0, 0.0, planner._radius[leg]]
    return y


@pytest.mark.parametrize(("x", "moved_to"), [(0.79, CREST - CLEAR), (0.83, CREST + CLEAR)])
def test_a_foothold_by_a_crest_moves_to_the_nearer_side(planner, x, moved_to):
    y = _walk_over_a_crest(planner)
    out = footholds.off_bends(planner, "LH", _ground(x, y))
    assert out[0] == pytest.approx(moved_to, abs=1e-9) and out[1] == pytest.approx(y, abs=1e-9)
    assert out[2] == pytest.approx(_ground(moved_to, y)[2], abs=1e-9)  # on that side's ground
    assert [leg for _, leg, _ in planner.bend_moves] == ["LH"]


def test_footholds_clear_of_the_crest_and_a_trots_stay_where_they_are(planner):
    y = _walk_over_a_crest(planner)
    far = _ground(0.95, y)
    np.testing.assert_array_equal(footholds.off_bends(planner, "LH", far), far)
    planner.sched.gait = GAITS["trot"]()
    near = _ground(0.79, y)
    np.testing.assert_array_equal(footholds.off_bends(planner, "LH", near), near)
    assert planner.bend_moves == []


def test_a_foot_just_past_the_crest_takes_the_ramps_normal(planner):
    y = _walk_over_a_crest(planner)
    n = planner._bend_side_normal(_ground(0.62, y), _ground(0.86, y))
    a = math.radians(25.0)
    np.testing.assert_allclose(n, [math.sin(a), 0.0, math.cos(a)], atol=1e-9)
    before = planner._bend_side_normal(_ground(0.5, y), _ground(0.74, y))  # just before it: the deck's
    np.testing.assert_allclose(before, [0.0, 0.0, 1.0], atol=1e-9)


def test_a_foothold_at_a_ramps_foot_stays_in_the_corner(planner):
    """A concave bend (flat, then up): no edge to slide off, the foothold is kept."""
    planner.sched.gait = GAITS["static_walk"]()
    planner.terrain = TerrainEstimator()
    y = float(planner.anchor["LH"][1])
    up = [np.array([x, y, max(x - CREST, 0.0) * TAN]) for x in [0.5, 0.62, 0.7, 1.0, 1.15, 1.3]]
    for i, p in enumerate(up):
        planner.terrain.add_foothold(("LH", "LF")[i // 3], p)
    planner.anchor["LH"] = up[1] + [0.0, 0.0, planner._radius["LH"]]
    near = np.array([0.79, y, 0.0])
    assert planner.terrain.bend_near(near, [1.0, 0.0]) is not None  # the bend is seen ...
    np.testing.assert_array_equal(footholds.off_bends(planner, "LH", near), near)  # ... and the foothold kept
    assert planner.bend_moves == []
