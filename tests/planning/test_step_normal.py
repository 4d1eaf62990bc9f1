"""LocomotionPlanner._step_normal: the surface normal under a foot from its own step."""

import math

import numpy as np
import pytest

from pronghorn.planning.footstep import TerrainPlane

SLOPE = math.radians(20.0)
P_PREV = np.array([0.35, 0.25, 0.02])


def _inclination(n):
    return math.acos(n[2] / np.linalg.norm(n))


def test_feet_start_on_the_flat_plane(planner):
    np.testing.assert_allclose(planner._normal, [0.0, 0.0, 1.0])
    assert set(planner.foot_normal) == set(planner.legs)
    for leg in planner.legs:
        np.testing.assert_allclose(planner.foot_normal[leg], [0.0, 0.0, 1.0])


def test_step_up_a_ramp_gives_its_normal(planner):
    run = 0.2
    p_new = P_PREV + [run, 0.0, run * math.tan(SLOPE)]
    n = planner._step_normal(P_PREV, p_new)
    assert np.linalg.norm(n) == pytest.approx(1.0)
    assert _inclination(n) == pytest.approx(SLOPE, abs=math.radians(1.0))
    assert n[0] < 0.0  # tilted toward −x: the ramp rises along +x
    np.testing.assert_allclose(n, [-math.sin(SLOPE), 0.0, math.cos(SLOPE)], atol=1e-12)


def test_stepping_down_the_same_ramp_gives_the_same_normal(planner):
    p_high = P_PREV + [0.2, 0.0, 0.2 * math.tan(SLOPE)]
    up = planner._step_normal(P_PREV, p_high)
    down = planner._step_normal(p_high, P_PREV)
    np.testing.assert_allclose(down, up, atol=1e-12)


def test_diagonal_step_tilts_along_the_step(planner):
    u = np.array([1.0, 1.0]) / math.sqrt(2.0)
    run = 0.15
    p_new = P_PREV + np.r_[run * u, run * math.tan(SLOPE)]
    n = planner._step_normal(P_PREV, p_new)
    assert _inclination(n) == pytest.approx(SLOPE, abs=1e-9)
    np.testing.assert_allclose(n[:2] / np.linalg.norm(n[:2]), -u, atol=1e-12)


def test_slope_across_the_step_comes_from_the_plane(planner):
    cross = math.radians(10.0)
    # the plane rises along +y
    planner._normal = np.asarray(TerrainPlane.from_slope(cross, heading_rad=math.pi / 2).normal)
    p_new = P_PREV + [0.2, 0.0, 0.2 * math.tan(SLOPE)]
    n = planner._step_normal(P_PREV, p_new)
    expected = np.array([-math.tan(SLOPE), -math.tan(cross), 1.0])
    np.testing.assert_allclose(n, expected / np.linalg.norm(expected), atol=1e-12)


def test_level_step_on_a_tilted_plane_overrides_the_plane_along_the_step(planner):
    """The plane says 10° along x, the foot stepped 20 cm along x without rising: flat along x."""
    planner._normal = np.asarray(TerrainPlane.from_slope(math.radians(10.0)).normal)
    n = planner._step_normal(P_PREV, P_PREV + [0.2, 0.0, 0.0])
    np.testing.assert_allclose(n, [0.0, 0.0, 1.0], atol=1e-12)


def test_short_step_returns_the_plane_normal(planner):
    tilted = np.asarray(TerrainPlane.from_slope(math.radians(12.0), heading_rad=0.7).normal)
    planner._normal = tilted.copy()
    run = 0.9 * planner.params.step_normal_min
    p_new = P_PREV + [run, 0.0, 0.5 * run]  # a steep but short step measures nothing
    n = planner._step_normal(P_PREV, p_new)
    np.testing.assert_allclose(n, tilted, atol=0.0)
    n[0] = 5.0  # a copy: the planner's plane normal is not aliased
    np.testing.assert_allclose(planner._normal, tilted, atol=0.0)
    np.testing.assert_allclose(planner._step_normal(P_PREV, P_PREV), tilted, atol=0.0)  # no step at all


def test_step_normal_min_is_a_runtime_parameter(planner):
    p_new = P_PREV + [0.2, 0.0, 0.2 * math.tan(SLOPE)]
    planner.params.step_normal_min = 0.25
    np.testing.assert_allclose(planner._step_normal(P_PREV, p_new), [0.0, 0.0, 1.0], atol=0.0)
    planner.params.step_normal_min = 0.15
    assert _inclination(planner._step_normal(P_PREV, p_new)) == pytest.approx(SLOPE, abs=1e-9)
