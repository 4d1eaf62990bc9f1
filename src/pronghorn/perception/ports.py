"""The perception ports of the robot program: a marker detector and a thermal camera.

The robot knows its targets relative to itself: a detector reports a marker's target point and
axis in the base frame, and the robot puts them into its estimated world frame (``to_world``).
The robot program finds its targets in its own camera frames (``perception.vision``); these
ports are the simulated ones kept for ``perception.simulated``: ``pronghorn.sim.perception`` (from
the simulator's truth with noise), the same served by a ``pronghorn plant`` process
(``pronghorn.robot.remote``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pronghorn.geometry import quat_matrix
from pronghorn.robot_io import MarkerDetector, MarkerSighting, ThermalCamera

__all__ = ["MarkerDetector", "MarkerSighting", "Perception", "ThermalCamera", "to_world"]


class Perception(NamedTuple):
    """What the robot knows of its site's targets, and its simulated perception ports.

    ``registry``: the site's targets and their tags (``MarkerSpec``), found in the camera frames.
    ``markers``, ``thermal``: a simulated detector and thermal camera (the plant's), used only
    under ``perception.simulated`` (either may be None: the robot has no such sensor).
    """

    markers: MarkerDetector | None = None
    thermal: ThermalCamera | None = None
    registry: dict | None = None


def to_world(seen: MarkerSighting, q_est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A sighting's point and axis in the estimated world frame at the estimated base pose q_est."""
    R = quat_matrix(q_est[3:7])
    axis = R @ np.asarray(seen.axis_B)
    return q_est[0:3] + R @ np.asarray(seen.point_B), axis / np.linalg.norm(axis)
