"""The mission's ``approach`` step: to a base pose seen from a marker, searching for it first.

The step steers by the marker's pose as the robot's map has it (``MissionRobot.perceive``:
detected in the camera's frames, fused, carried by the estimator while out of view):

- while the marker is not in the map, it looks for ``SEARCH_AFTER_S`` (the camera's first
  frames), then turns in place at ``SEARCH_RATE``; after a full turn it fails with the map's
  reason;
- while the marker's face direction is not known yet (it was seen only from afar), it closes in
  along the line of sight, to the standoff without the lateral offset;
- then it goes to ``standoff`` in front of the face and ``lateral`` to its left, facing it.

It never moves on a guessed pose: no map entry, no motion but the search's turn.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Approach", "base_velocity", "yaw_of", "wrap", "GAIN", "SEARCH_AFTER_S", "SEARCH_RATE"]

SEARCH_AFTER_S = 2.0  # an approach looks this long before it turns to search [s]
# the search's turn rate [rad/s]: a static walk turning in place fell at 0.2 rad/s (after 5 s,
# flat ground) and held at 0.15; the search turns slower still, on ice too
SEARCH_RATE = 0.12
# the position loop's gain [1/s]: a static walk moves its base only as its support triangles
# allow, about a second behind the command, and at 1.0 the course's last approach swung ±7 cm
# sideways at the button's stand-off for 45 s without settling (seed 8 of the Monte Carlo)
GAIN = 0.5


class Approach:
    """One approach step's state: its velocity command and how far it has turned searching."""

    def __init__(self) -> None:
        self.velocity = np.zeros(3)
        self.searched = 0.0  # turned while searching [rad]
        self._yaw: float | None = None

    def update(self, node, args: dict, q: np.ndarray, yaw: float, elapsed: float) -> tuple[bool, str]:
        """(done, why it failed) this tick; sets ``velocity`` (v_x, v_y, ω_z, base yaw frame)."""
        marker = args["marker"]
        seen = node.perceive(marker, need_axis=False)
        if seen is None:
            return False, self._search(node, marker, yaw, elapsed)
        self.searched, self._yaw = 0.0, None
        face, axis = seen
        known = bool(np.isfinite(axis).all())
        lateral = args["lateral"]
        if known:
            want_yaw = math.atan2(axis[1], axis[0])  # facing the target
        else:  # its face's direction is not known yet: close in on it along the line of sight
            sight = face[0:2] - q[0:2]
            want_yaw, lateral = math.atan2(sight[1], sight[0]), 0.0
        c, si = math.cos(want_yaw), math.sin(want_yaw)
        goal = face[0:2] - args["standoff"] * np.array([c, si]) - lateral * np.array([-si, c])
        err = goal - q[0:2]
        yaw_err = wrap(want_yaw - yaw)
        if known and np.linalg.norm(err) < 0.015 and abs(yaw_err) < 0.03:
            self.velocity = np.zeros(3)
            return True, ""
        v_W = err * GAIN
        n = float(np.linalg.norm(v_W))
        if n > args["speed"]:
            v_W *= args["speed"] / n
        self.velocity = base_velocity(v_W, yaw, want_yaw)
        return False, ""

    def _search(self, node, marker: str, yaw: float, elapsed: float) -> str:
        """Turn in place looking for the marker (after the camera's first look); give up after a turn."""
        self.velocity = np.zeros(3)
        if elapsed < SEARCH_AFTER_S:
            return ""
        if self._yaw is not None:
            self.searched += abs(wrap(yaw - self._yaw))
        self._yaw = yaw
        if self.searched >= 2.0 * math.pi:
            return f"{node.perceive_why(marker)}: not found in a full turn"
        self.velocity = np.array([0.0, 0.0, SEARCH_RATE])
        return ""


def base_velocity(v_W: np.ndarray, yaw: float, yaw_ref: float) -> np.ndarray:
    """(v_x, v_y, ω_z) in the base's yaw frame for a world velocity, steering the yaw to ``yaw_ref``."""
    c, s = math.cos(yaw), math.sin(yaw)
    vx, vy = c * v_W[0] + s * v_W[1], -s * v_W[0] + c * v_W[1]
    wz = float(np.clip(1.5 * wrap(yaw_ref - yaw), -0.3, 0.3))
    return np.array([vx, vy, wz])


def yaw_of(q: np.ndarray) -> float:
    """The base's yaw in a configuration q."""
    x, y, z, w = q[3:7]  # Pinocchio's order
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def wrap(a: float) -> float:
    """An angle wrapped to [-π, π)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
