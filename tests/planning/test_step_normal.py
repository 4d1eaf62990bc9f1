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


def _pyramid_edges(n, mu):
    """The four edge directions of the inscribed friction pyramid about unit normal n."""
    t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    s = mu / math.sqrt(2.0)
    return [n + s * (a * t1 + b * t2) for a in (-1, 1) for b in (-1, 1)]


def test_a_foot_just_past_a_ramps_edge_gets_a_cone_inside_both_surfaces():
    from pronghorn.estimation.terrain import NORMAL_DOUBT_MIN, doubtful_normal

    flat = np.array([0.0, 0.0, 1.0])
    ramp = np.array([0.0, -math.sin(math.radians(21.6)), math.cos(math.radians(21.6))])
    n, doubt = doubtful_normal(flat, ramp)  # the step says flat, the plane says ramp
    assert doubt == pytest.approx(math.radians(10.8))
    np.testing.assert_allclose(n, (flat + ramp) / np.linalg.norm(flat + ramp))
    # the grip's narrowed μ: every force of the pyramid about n with it lies in both true cones
    mu, mu_true = 0.54, 0.6
    narrowed = math.tan(math.atan(mu) - doubt)
    for edge in _pyramid_edges(n, narrowed):
        for surface in (flat, ramp):
            along = edge @ surface
            assert np.linalg.norm(edge - along * surface) <= mu_true * along
    # without the doubt, the cone about the flat's normal is not inside the ramp's
    assert any(np.linalg.norm(e - (e @ ramp) * ramp) > mu_true * (e @ ramp) for e in _pyramid_edges(flat, mu))
    # agreeing normals (within NORMAL_DOUBT_MIN) are left as the step measured them
    near = np.array([0.0, -math.sin(NORMAL_DOUBT_MIN * 0.9), math.cos(NORMAL_DOUBT_MIN * 0.9)])
    n, doubt = doubtful_normal(near, flat)
    assert doubt == 0.0 and n is near


def test_the_grip_narrows_the_cone_of_a_foot_in_doubt(planner):
    leg = planner.legs[0]
    mu = planner.grip._contact_mu(0, 0.0)
    planner.normal_doubt[leg] = math.radians(10.0)
    narrowed = planner.grip._contact_mu(0, 0.0)
    assert narrowed == pytest.approx(math.tan(math.atan(mu) - math.radians(10.0)), abs=1e-3)
    planner.normal_doubt[leg] = 0.0
    assert planner.grip._contact_mu(0, 0.0) == mu


def test_a_foot_in_doubt_is_judged_about_the_surface_that_reads_the_larger_ratio():
    from pronghorn.planning.grip import _judged_normal

    flat = np.array([0.0, 0.0, 1.0])
    ramp = np.array([-math.sin(math.radians(25.0)), 0.0, math.cos(math.radians(25.0))])
    mid = (flat + ramp) / np.linalg.norm(flat + ramp)
    weight = np.array([0.0, 0.0, 120.0])  # a foot holding the robot up: its force is vertical
    # about the ramp it is at tan 25° (0.47) of its normal force, about the bisector at tan 12.5°
    assert _judged_normal(mid, (ramp, flat), weight) == pytest.approx(ramp.tolist())
    pushed = 120.0 * ramp + 20.0 * np.array([1.0, 0.0, 0.0])  # along the ramp's normal: flat reads more
    assert _judged_normal(mid, (ramp, flat), pushed) == pytest.approx(flat.tolist())
    # a foot not in doubt keeps its normal; a candidate the force does not press is not taken
    assert _judged_normal(ramp, None, weight) == pytest.approx(ramp.tolist())
    tilted = np.array([math.sin(math.radians(95.0)), 0.0, math.cos(math.radians(95.0))])
    assert _judged_normal(mid, (tilted, flat), weight) == pytest.approx(flat.tolist())
