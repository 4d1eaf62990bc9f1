"""The perception ports of the robot program: a marker detector and a thermal camera.

A detector reports a marker's target point and axis in the base frame; the robot's map
(``perception.markers``) puts its sightings into the estimated world frame. The robot program
finds its targets in its own camera frames (``perception.vision``); these ports are the simulated
ones kept for ``perception.simulated``: ``pronghorn.sim.perception`` (from the simulator's truth
with noise), the same served by a ``pronghorn plant`` process (``pronghorn.robot.remote``).
"""

from __future__ import annotations

from typing import NamedTuple

from pronghorn.robot_io import MarkerDetector, MarkerSighting, ThermalCamera

__all__ = ["MarkerDetector", "MarkerSighting", "Perception", "ThermalCamera"]


class Perception(NamedTuple):
    """What the robot knows of its site's targets, and its simulated perception ports.

    ``registry``: the site's targets and their tags (``MarkerSpec``), found in the camera frames.
    ``markers``, ``thermal``: a simulated detector and thermal camera (the plant's), used only
    under ``perception.simulated`` (either may be None: the robot has no such sensor).
    """

    markers: MarkerDetector | None = None
    thermal: ThermalCamera | None = None
    registry: dict | None = None
