"""The terrain plane recovered from footholds on flat ground and on a 20° slope."""

import numpy as np
import pytest

from pronghorn.estimation.terrain import TerrainEstimator
from pronghorn.planning.footstep import TerrainPlane

FEET = {"LF": (0.35, 0.2), "LH": (-0.35, 0.2), "RF": (0.35, -0.2), "RH": (-0.35, -0.2)}


def test_flat_ground_is_flat():
    est = TerrainEstimator()
    for foot, (x, y) in FEET.items():
        est.add_foothold(foot, [x, y, 0.03])
    np.testing.assert_allclose(est.plane.normal, [0, 0, 1], atol=1e-12)
    assert est.plane.height(1.0, 2.0) == pytest.approx(0.03)


def test_slope_with_noisy_footholds():
    truth = TerrainPlane.from_slope(np.deg2rad(20.0), height=0.05)
    rng = np.random.default_rng(0)
    est = TerrainEstimator()
    for k in range(3):
        for foot, (x, y) in FEET.items():
            x += 0.2 * k
            est.add_foothold(foot, [x, y, truth.height(x, y) + 0.002 * rng.standard_normal()])
    assert est.slope_rad == pytest.approx(np.deg2rad(20.0), abs=np.deg2rad(1.0))
    assert est.plane.height(0.5, 0.0) == pytest.approx(truth.height(0.5, 0.0), abs=0.01)


def test_collinear_or_too_few_footholds_keep_the_previous_plane():
    est = TerrainEstimator()
    est.add_foothold("LF", [0.0, 0.0, 0.5])
    est.add_foothold("LH", [1.0, 0.0, 0.7])
    assert est.plane.normal == (0.0, 0.0, 1.0)  # two points: nothing to fit
    est.add_foothold("RF", [2.0, 0.0, 0.9])  # three points on a line
    assert est.plane.normal == (0.0, 0.0, 1.0)


def test_bad_foothold_is_rejected():
    with pytest.raises(ValueError):
        TerrainEstimator().add_foothold("LF", [0.0, np.nan, 0.0])
