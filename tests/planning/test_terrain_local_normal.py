"""TerrainEstimator.local_normal: the slope under a foot from the footholds around it."""

import math

import numpy as np
import pytest

from pronghorn.estimation.terrain import TerrainEstimator
from pronghorn.planning.footstep import TerrainPlane

SLOPE = math.radians(20.0)
FEET = {"LF": (0.35, 0.25), "LH": (-0.35, 0.25), "RF": (0.35, -0.25), "RH": (-0.35, -0.25)}
RAMP_START = 0.3  # the ramp rises along +x from here


def _ramp(x):
    return math.tan(SLOPE) * max(x - RAMP_START, 0.0)


def _inclination(n):
    return math.acos(n[2] / np.linalg.norm(n))


def _flat_then_left_side_on_ramp(cross_slope=0.0):
    """Four flat footholds, then the left feet step up the ramp in line (y = 0.25)."""
    est = TerrainEstimator(history=1)
    g_y = math.tan(cross_slope)
    for foot, (x, y) in FEET.items():
        est.add_foothold(foot, [x, y, g_y * y])
    for foot, x in (("LF", 0.45), ("LH", 0.6), ("LF", 0.75)):
        est.add_foothold(foot, [x, 0.25, _ramp(x) + g_y * 0.25])
    # the four-feet plane lags the ramp: here it is the flat ground (across-slope only)
    est.plane = TerrainPlane.from_slope(cross_slope, heading_rad=math.pi / 2)
    return est


def test_local_normal_sees_the_ramp_the_plane_does_not():
    est = _flat_then_left_side_on_ramp()
    assert est.slope_rad == pytest.approx(0.0, abs=1e-12)
    n = est.local_normal([0.6, 0.25, _ramp(0.6)])
    assert n is not None
    assert np.linalg.norm(n) == pytest.approx(1.0)
    assert _inclination(n) == pytest.approx(SLOPE, abs=math.radians(1.0))
    # rising along +x: the normal leans back toward −x, nothing sideways, and points up
    assert n[0] < 0.0 and n[2] > 0.0
    assert abs(n[1]) < 1e-9
    np.testing.assert_allclose(n, [-math.sin(SLOPE), 0.0, math.cos(SLOPE)], atol=1e-9)


def test_slope_across_the_line_comes_from_the_plane():
    """In-line footholds say nothing across the line; the plane's 10° roll is kept."""
    cross = math.radians(10.0)
    est = _flat_then_left_side_on_ramp(cross_slope=cross)
    n = est.local_normal([0.6, 0.25, _ramp(0.6)])
    assert n is not None
    expected = np.array([-math.tan(SLOPE), -math.tan(cross), 1.0])
    np.testing.assert_allclose(n, expected / np.linalg.norm(expected), atol=1e-9)


def test_noisy_footholds_stay_within_a_degree():
    rng = np.random.default_rng(3)
    est = TerrainEstimator(history=1)
    for foot, (x, y) in FEET.items():
        est.add_foothold(foot, [x, y, 0.0])
    for k, x in enumerate(np.linspace(0.4, 0.8, 6)):
        foot = "LF" if k % 2 == 0 else "LH"
        y = 0.25 + 0.005 * rng.standard_normal()
        est.add_foothold(foot, [x, y, _ramp(x) + 0.001 * rng.standard_normal()])
    est.plane = TerrainPlane()
    n = est.local_normal([0.6, 0.25, _ramp(0.6)], radius=0.22)  # not the flat LF foothold
    assert n is not None
    assert _inclination(n) == pytest.approx(SLOPE, abs=math.radians(1.0))
    assert n[0] < 0.0


def test_fewer_than_three_footholds_in_the_radius_give_none():
    est = _flat_then_left_side_on_ramp()
    # around (0.75, 0.25) with r = 0.16 only the footholds at x = 0.6 and 0.75 are inside
    assert est.local_normal([0.75, 0.25, 0.0], radius=0.16) is None
    assert est.local_normal([5.0, 5.0, 0.0]) is None  # nothing nearby
    assert TerrainEstimator().local_normal([0.0, 0.0, 0.0]) is None  # no footholds at all
    # the radius is horizontal: height does not push a foothold out
    assert est.local_normal([0.6, 0.25, 3.0]) is not None


def test_footholds_bunched_together_give_none():
    est = TerrainEstimator()
    for k, foot in enumerate(("LF", "LH", "RF")):
        est.add_foothold(foot, [0.5 + 0.005 * k, 0.2, 0.01 * k])
    assert est.local_normal([0.5, 0.2, 0.0]) is None  # 1 cm of spread < 5 cm
    assert est.local_normal([0.5, 0.2, 0.0], min_spread=0.005) is not None


def test_spread_threshold_is_honoured():
    est = _flat_then_left_side_on_ramp()
    p = [0.6, 0.25, _ramp(0.6)]
    assert est.local_normal(p, min_spread=0.05) is not None
    assert est.local_normal(p, min_spread=1.0) is None  # 30 cm of footholds is not 1 m


def test_old_footholds_are_forgotten():
    """Only the latest 16 footholds count: after walking on, the ramp near x = 0.6 is unknown."""
    est = _flat_then_left_side_on_ramp()
    for k in range(16):
        est.add_foothold("RF", [3.0 + 0.1 * k, -0.25, 0.0])
    assert est.local_normal([0.6, 0.25, _ramp(0.6)]) is None
