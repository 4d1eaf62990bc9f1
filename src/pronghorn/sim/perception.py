"""Simulated perception: a marker detector and a thermal camera that read the simulator.

These are simulated sensors, on the plant's side of the seam: the detector reports the marker's
true pose relative to the true base, with Gaussian noise (``noise_m`` plus 0.5 % of the range),
up to ``max_range_m`` ahead; the thermal camera renders the scene (``sim.cameras``). The robot
program sees only what they report.
"""

from __future__ import annotations

import numpy as np

from pronghorn.robot_io import MarkerSighting
from pronghorn.sim.cameras import CameraParams, Cameras
from pronghorn.sim.world import Simulator

__all__ = ["SimMarkerDetector", "SimThermalCamera"]


class SimMarkerDetector:
    """Markers of a simulated world.

    ``faces``: each marker's (body, target point in the body's frame, axis into the target in it).
    """

    def __init__(
        self,
        sim: Simulator,
        faces: dict[str, tuple[str, tuple, tuple]],
        seed: int = 0,
        max_range_m: float = 6.0,
        noise_m: float = 0.002,
    ) -> None:
        self.sim, self.faces = sim, dict(faces)
        self.markers = tuple(faces)
        self.max_range_m, self.noise_m = max_range_m, noise_m
        self._rng = np.random.default_rng(seed)

    def detect(self, marker: str) -> MarkerSighting | None:
        """The marker seen from the true base now, with noise; None out of view."""
        if marker not in self.faces:
            known = ", ".join(self.markers) or "none"
            raise ValueError(f"unknown marker '{marker}' (in this world: {known})")
        sim = self.sim
        name, point, axis = self.faces[marker]
        body = sim.model.body(name).id
        R_true = sim.base_rotation()
        p_true = sim.data.qpos[0:3]
        R_body = sim.data.xmat[body].reshape(3, 3)
        face_W = sim.data.xpos[body] + R_body @ np.asarray(point)
        rel = R_true.T @ (face_W - p_true)
        if rel[0] <= 0.0 or np.linalg.norm(rel) > self.max_range_m:
            return None
        rel = rel + self._rng.normal(0.0, self.noise_m + 0.005 * float(np.linalg.norm(rel)), 3)
        return MarkerSighting(rel, R_true.T @ (R_body @ np.asarray(axis, dtype=float)))


class SimThermalCamera:
    """The thermal image's maximum, rendered on demand (one frame, about 40 ms)."""

    def __init__(self, sim: Simulator, params: CameraParams | None = None, seed: int = 0) -> None:
        self.sim, self.params, self.seed = sim, params or CameraParams(), seed
        self._cameras = None
        self.error = ""  # why the last render failed

    def max_temperature(self) -> float:
        """The hottest pixel now [°C]; NaN (with the reason in ``error``) where nothing renders."""
        try:
            if self._cameras is None:
                self._cameras = Cameras(self.sim, self.params, seed=self.seed)
            _, _, temp = self._cameras.render(self.sim.data.qpos)
        except Exception as err:  # no OpenGL here
            self.error = str(err)
            return float("nan")
        return float(np.max(temp))
