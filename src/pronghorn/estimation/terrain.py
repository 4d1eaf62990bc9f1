"""Terrain plane from recent stance footholds (the paper's "inclined terrain information").

A least-squares plane through the last footholds of each foot: the normal is the
singular vector of the centred points with the smallest singular value, oriented
up. Fewer than three footholds, or footholds (nearly) on a line, keep the previous
estimate: a plane through a line is not determined.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from pronghorn.estimation.bends import Bend, find_bend
from pronghorn.geometry import TerrainPlane

__all__ = [
    "TerrainEstimator",
    "doubtful_normal",
    "gradient_normal",
    "height_gradient",
    "line_fit",
    "NORMAL_DOUBT_MIN",
]


def line_fit(points: np.ndarray, plane_normal, min_spread: float):
    """(centroid, height gradient) of footholds that lie roughly along a line, or None.

    z is regressed on the coordinate along the points' principal direction; the slope across
    it comes from the plane with normal ``plane_normal``. ``None`` when the points spread less
    than ``min_spread`` along their line (for two points: closer than ``min_spread``).
    """
    centre = points.mean(axis=0)
    xy = points[:, :2] - centre[:2]
    w, vecs = np.linalg.eigh(xy.T @ xy)
    if math.sqrt(w[-1] / len(points)) * 2.0 < min_spread:
        return None
    u = vecs[:, -1]
    g = height_gradient(plane_normal)
    s = xy @ u
    z = points[:, 2] - points[:, :2] @ g
    b = float(s @ (z - z.mean()) / (s @ s))  # slope along u beyond the plane's
    return centre, g + b * u


def gradient_normal(g) -> np.ndarray:
    """Unit normal (pointing up) of the surface z = g · (x, y) + c."""
    out = np.array([-g[0], -g[1], 1.0])
    return out / np.linalg.norm(out)


def height_gradient(normal) -> np.ndarray:
    """Height gradient (dz/dx, dz/dy) of a plane with upward ``normal`` (``gradient_normal``'s inverse)."""
    n = np.asarray(normal, dtype=float)
    return np.array([-n[0] / n[2], -n[1] / n[2]])


# a foot's step and the four-feet plane disagreeing by more than this is a foot at a bend
NORMAL_DOUBT_MIN = math.radians(5.0)


def doubtful_normal(step: np.ndarray, plane: np.ndarray) -> tuple[np.ndarray, float]:
    """A foot's normal where its step and the terrain plane disagree, and the doubt about it [rad].

    With no footholds around it to fit, a foot's surface is either what its own step measured or
    the four-feet plane. Just past a ramp's bottom edge the step (from the flat) says flat and the
    plane says ramp, and the ramp is right: a cone about the step's normal pushed a hind foot up
    the 21.6° ramp at 0.92 of its true normal force, and it slid (measured, the course at seed 7).
    Just onto a ramp the plane is wrong instead. Where they differ by more than
    ``NORMAL_DOUBT_MIN`` the foot gets their bisector and a doubt of half the angle between
    them: a friction cone about the bisector narrowed by the doubt (``planning.grip.Grip``) lies inside the
    cones about both.
    """
    angle = math.acos(min(max(float(step @ plane), -1.0), 1.0))
    if angle <= NORMAL_DOUBT_MIN:
        return step, 0.0
    mid = step + plane
    return mid / np.linalg.norm(mid), 0.5 * angle


class TerrainEstimator:
    """Plane fit over the last ``history`` touchdowns of every foot.

    Args:
        history: Footholds kept per foot.
        min_spread: Smallest second singular value of the centred footholds [m] for the
            fit to be trusted (collinear footholds are rejected).
    """

    def __init__(self, history: int = 2, min_spread: float = 0.05) -> None:
        if history < 1:
            raise ValueError("history must be >= 1")
        self._points: dict[str, deque] = {}
        self._recent: deque = deque(maxlen=16)  # the latest footholds of all feet
        self._history = history
        self._min_spread = min_spread
        self.plane = TerrainPlane()

    def add_foothold(self, foot: str, p_W) -> TerrainPlane:
        """Record a touchdown position and refit; returns the current plane."""
        p = np.asarray(p_W, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError("foothold must be 3 finite values")
        self._points.setdefault(foot, deque(maxlen=self._history)).append(p)
        self._recent.append(p)
        self._fit()
        return self.plane

    def _fit(self) -> None:
        pts = np.array([p for d in self._points.values() for p in d])
        if len(pts) < 3:
            return
        centred = pts - pts.mean(axis=0)
        _, sv, vt = np.linalg.svd(centred, full_matrices=False)
        if sv[1] < self._min_spread:
            return
        n = vt[-1]
        if n[2] < 0:
            n = -n
        if n[2] < 0.2:  # steeper than ~78°: not ground the robot walks on
            return
        self.plane = TerrainPlane(tuple(n), float(n @ pts.mean(axis=0)))

    def local_height(self, x: float, y: float, radius: float = 0.2, min_spread: float = 0.05) -> float | None:
        """Ground height at (x, y) from the recent footholds around it (see ``local_normal``).

        The four-feet plane is wrong where the ground bends: at a ramp's crest it passes
        above the ramp under the hind feet, which then aim for footholds in the air (measured:
        10 cm). ``None`` when fewer than 3 footholds lie within ``radius`` or they spread less
        than ``min_spread`` along their line.
        """
        fit = self._local_fit(np.array([x, y, 0.0]), radius, min_spread)
        if fit is None:
            return None
        centre, g = fit
        return float(centre[2] + g[0] * (x - centre[0]) + g[1] * (y - centre[1]))

    def _local_fit(self, p: np.ndarray, radius: float, min_spread: float):
        """(centroid, height gradient) of the footholds near p, or None."""
        pts = [q for q in self._recent if math.hypot(q[0] - p[0], q[1] - p[1]) <= radius]
        if len(pts) < 3:
            return None
        return line_fit(np.array(pts), self.plane.normal, min_spread)

    def local_normal(self, p_W, radius: float = 0.2, min_spread: float = 0.05) -> np.ndarray | None:
        """Surface normal near a foothold from the recent footholds of all feet around it.

        Feet of one side step in line, so the footholds near a point determine the slope
        along that line only: z is regressed on the coordinate along their principal
        direction, and the slope across comes from the plane. The front feet have stepped
        where the hind feet land, so at the foot of a ramp this sees the ramp before the
        four-feet plane does. ``None`` when fewer than 3 footholds lie within ``radius`` or
        they spread less than ``min_spread`` [m].
        """
        fit = self._local_fit(np.asarray(p_W, dtype=float), radius, min_spread)
        if fit is None:
            return None
        return gradient_normal(fit[1])

    def bend_near(self, p_W, direction) -> Bend | None:
        """The bend in the ground nearest the foothold p_W along ``direction``, from the recent footholds."""
        return find_bend(list(self._recent), p_W, direction)

    @property
    def slope_rad(self) -> float:
        """Inclination of the current plane."""
        n = np.asarray(self.plane.normal)
        return float(np.arccos(np.clip(n[2] / np.linalg.norm(n), -1.0, 1.0)))
