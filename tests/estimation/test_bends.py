"""Bends in the ground along a step, from footholds (estimation.bends), checked on known profiles."""

import math

import numpy as np
import pytest

from pronghorn.estimation.bends import find_bend
from pronghorn.estimation.terrain import TerrainEstimator

CREST = 0.8  # x of a 25° descent's crest [m]
TAN = math.tan(math.radians(25.0))


def _crest_profile(xs, y=0.2):
    """Ground points on a deck at z = 0 that becomes a 25° ramp down at x = CREST."""
    return np.array([[x, y, -max(x - CREST, 0.0) * TAN] for x in xs])


def test_a_crest_is_found_where_the_deck_and_the_ramp_meet():
    pts = _crest_profile([0.45, 0.6, 0.72, 1.0, 1.15, 1.3])
    p = np.array([0.78, 0.2, 0.0])  # a hind foot's foothold 2 cm before the crest
    bend = find_bend(pts, p, np.array([1.0, 0.0]))
    assert bend is not None
    assert bend.s == pytest.approx(CREST - p[0], abs=1e-9)
    assert bend.angle == pytest.approx(math.radians(25.0), abs=1e-9)
    assert bend.before[1] == pytest.approx(0.0, abs=1e-9) and bend.after[1] == pytest.approx(-TAN)
    assert bend.height(-0.1) == pytest.approx(0.0, abs=1e-9)  # on the deck
    assert bend.height(0.12) == pytest.approx(-0.1 * TAN)  # on the ramp, 10 cm past the crest


def test_flat_or_evenly_sloped_ground_has_no_bend():
    rng = np.random.default_rng(0)
    xs = np.linspace(0.2, 1.4, 8)
    flat = np.array([[x, 0.2, rng.normal(0, 0.001)] for x in xs])
    ramp = np.array([[x, 0.2, -x * TAN + rng.normal(0, 0.001)] for x in xs])
    for pts in (flat, ramp):
        assert find_bend(pts, np.array([0.8, 0.2, 0.0]), np.array([1.0, 0.0])) is None


def test_a_bend_of_less_than_min_angle_or_off_the_corridor_is_not_one():
    slope = math.tan(math.radians(5.0))
    gentle = np.array([[x, 0.2, -max(x - CREST, 0.0) * slope] for x in np.linspace(0.4, 1.3, 7)])
    assert find_bend(gentle, np.array([0.8, 0.2, 0.0]), np.array([1.0, 0.0])) is None
    pts = _crest_profile([0.45, 0.6, 0.72, 1.0, 1.15, 1.3], y=0.45)  # the other side's feet, 25 cm across
    assert find_bend(pts, np.array([0.78, 0.2, 0.0]), np.array([1.0, 0.0])) is None


def test_too_few_footholds_or_no_direction_give_none():
    pts = _crest_profile([0.6, 1.0, 1.15])  # one foothold before the crest
    assert find_bend(pts, np.array([0.78, 0.2, 0.0]), np.array([1.0, 0.0])) is None
    assert find_bend(_crest_profile([0.45, 0.6, 1.0, 1.15]), np.array([0.78, 0.2, 0]), np.zeros(2)) is None


def test_the_terrain_estimator_finds_the_crest_from_its_recent_footholds():
    terrain = TerrainEstimator()
    for i, p in enumerate(_crest_profile([0.45, 0.6, 0.72, 1.0, 1.15, 1.3])):
        terrain.add_foothold(("LH", "LF")[i // 3], p)
    bend = terrain.bend_near(np.array([0.82, 0.2, 0.0]), np.array([1.0, 0.0]))
    assert bend is not None and bend.s == pytest.approx(-0.02, abs=1e-9)
