"""The simulated RGB and thermal cameras (offscreen rendering with MUJOCO_GL=egl)."""

import os

import numpy as np
import pytest

from pronghorn.model import load_robot
from pronghorn.scenarios.terrain import _box
from pronghorn.sim.cameras import CameraParams, Cameras, thermal_image
from pronghorn.sim.world import Simulator, flat_ground


def _scene(hot: bool):
    def build(spec):
        flat_ground(spec)
        name = "hot_component" if hot else "cabinet"
        _box(spec, name, (1.6, 0.0, 0.35), (0.1, 0.25, 0.2), 0.8, rgba=(0.6, 0.6, 0.6, 1))

    return [build]


def _cameras(hot: bool):
    os.environ.setdefault("MUJOCO_GL", "egl")
    sim = Simulator(load_robot("anymal_c"), _scene(hot))
    q = sim.data.qpos.copy()
    q[2] = 0.52
    cams = Cameras(sim, CameraParams(noise_c=0.3), seed=0)
    try:
        return cams, cams.render(q)
    except Exception as err:  # no OpenGL context on this machine
        if os.environ.get("CI"):
            raise
        pytest.skip(f"offscreen rendering unavailable: {err}")


def test_the_thermal_camera_sees_the_hot_component_at_its_temperature():
    cams, (rgb, thermal, temp) = _cameras(hot=True)
    assert rgb.shape == (240, 320, 3) and rgb.std() > 5.0  # a real picture, not a blank
    assert thermal.shape == (240, 320, 3)
    hot = temp > 60.0
    assert hot.mean() > 0.02  # the box fills part of the view
    assert abs(np.median(temp[hot]) - 85.0) < 0.1 and temp.max() < 85.0 + 5 * 0.3
    cold, (_, _, temp_cold) = _cameras(hot=False)
    assert temp_cold.max() < 40.0  # the same box, not hot: ambient (and the robot's 38 °C)


def test_thermal_image_maps_geometry_ids_to_temperatures():
    params = CameraParams(noise_c=0.0)
    ids = np.array([[0, 1], [-1, 2]])
    image, temp = thermal_image(ids, np.array([20.0, 50.0, 90.0]), params, np.random.default_rng(0))
    np.testing.assert_allclose(temp, [[20.0, 50.0], [params.ambient_c, 90.0]])
    assert image.dtype == np.uint8 and image[1, 1].sum() > image[0, 0].sum()  # hotter is brighter


def test_bad_camera_parameters_are_refused():
    with pytest.raises(ValueError, match="rate"):
        CameraParams(rate_hz=0.0).validate()
    with pytest.raises(ValueError, match="size"):
        CameraParams(width=4).validate()
