"""The Raibert footstep planner: nominal at rest, ahead when commanded, bounded, on the terrain."""

import numpy as np
import pytest

from pronghorn.planning.footstep import TerrainPlane, VelocityLimits, clamp_command, raibert_foothold

NOM = np.array([0.35, 0.2, 0.0])
BASE = np.array([0.0, 0.0, 0.5])


def test_at_rest_the_foothold_is_nominal():
    p = raibert_foothold(NOM, BASE, np.zeros(3), np.zeros(3), 0.6, 0.3)
    np.testing.assert_allclose(p, NOM, atol=1e-12)


def test_forward_command_moves_the_foothold_ahead_by_the_hip_travel():
    p = raibert_foothold(NOM, BASE, np.array([0.2, 0, 0]), np.array([0.2, 0, 0]), 0.6, 0.3)
    assert p[0] == pytest.approx(NOM[0] + 0.2 * (0.3 + 0.3))
    assert p[1] == pytest.approx(NOM[1])


def test_velocity_error_feedback_steps_toward_the_motion():
    slow = raibert_foothold(NOM, BASE, np.array([0.0, 0, 0]), np.zeros(3), 0.6, 0.3)
    fast = raibert_foothold(NOM, BASE, np.array([0.4, 0, 0]), np.zeros(3), 0.6, 0.3)
    assert fast[0] > slow[0]


def test_turning_rotates_the_nominal_offset():
    p = raibert_foothold(NOM, BASE, np.zeros(3), np.array([0, 0, 0.5]), 0.6, 0.3)
    r0, r1 = NOM[:2] - BASE[:2], p[:2] - BASE[:2]
    angle = np.arctan2(r1[1], r1[0]) - np.arctan2(r0[1], r0[0])
    assert angle == pytest.approx(0.5 * 0.6, abs=1e-9)
    assert np.linalg.norm(r1) == pytest.approx(np.linalg.norm(r0))


def test_reach_bounds_the_step():
    p = raibert_foothold(NOM, BASE, np.array([3.0, 0, 0]), np.array([3.0, 0, 0]), 0.6, 0.3, reach=0.15)
    assert np.linalg.norm(p[:2] - NOM[:2]) == pytest.approx(0.15)


def test_footholds_lie_on_the_terrain_plane():
    plane = TerrainPlane.from_slope(np.deg2rad(20.0), height=0.1)
    p = raibert_foothold(NOM, BASE, np.zeros(3), np.array([0.2, 0.0, 0.0]), 0.6, 0.3, terrain=plane)
    n = np.asarray(plane.normal)
    assert n @ p == pytest.approx(plane.offset)
    assert plane.height(0.0, 0.0) == pytest.approx(0.1)
    assert plane.height(1.0, 0.0) == pytest.approx(0.1 + np.tan(np.deg2rad(20.0)))


def test_commands_are_clamped_and_the_clamp_is_reported():
    out, clamped = clamp_command([1.0, -0.5, 0.1], VelocityLimits(vx=0.5, vy=0.2, wz=0.6))
    np.testing.assert_allclose(out, [0.5, -0.2, 0.1])
    assert clamped
    out, clamped = clamp_command([0.1, 0.0, 0.0], VelocityLimits())
    assert not clamped


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, 0], [0, np.inf, 0]])
def test_bad_input_is_rejected(bad):
    with pytest.raises(ValueError):
        raibert_foothold(NOM, BASE, np.zeros(3), bad, 0.6, 0.3)
    with pytest.raises(ValueError):
        clamp_command(bad, VelocityLimits())
