"""The robot program's camera perception: tags in the head camera's frames, the thermal hot spot.

The tags give the map of the site's targets (``MarkerMap``).

``Vision`` runs on the frames that arrive in the ``SensorFrame`` (``images``), as a real camera's
would. A step that needs a camera asks for it (``want``: for the next second, at the rate it
chooses); while someone wants it, the robot's I/O is asked for its frames
(``CameraControl.set_camera_rate``, where the I/O renders or streams on demand), and each frame is
handled once:

- head (RGB): ``TagDetector`` finds the site's tags (the registry's ids and sizes); each tag's
  target is fused into the ``MarkerMap`` at the estimated base pose of the frame's stamp (a short
  history of the estimate, so a camera's latency is accounted for);
- thermal (°C per pixel): the hottest pixel, its bearing from the base and the target whose
  tracked position is nearest that bearing (``HotSpot``).

With ``simulated=True`` (``--set perception.simulated=true``) the tags are not looked for in
images: the simulated detector of the plant gives each sighting (the true pose with noise), at
the same rate, into the same map. Only for speed experiments.

A missing frame (wanted, none for ``3 / rate`` s), a frame that cannot be read (black, blank,
wrong size) and a target whose sightings disagree (wrong intrinsics or tag size) each leave a
reason (``why``) and give no target.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from pronghorn.geometry import quat_matrix
from pronghorn.perception.apriltag import PinholeCamera, TagDetector
from pronghorn.perception.markers import MarkerMap, MarkerSpec, Sighting, sighting_of_tag

__all__ = ["Vision", "HotSpot", "camera_model"]

SIM_SIGMA_DEG = 1.0  # the simulated detector's axis: 1σ [deg]
NEAR_M = 0.5  # a hot spot belongs to the target nearest its line of sight, up to this far [m]


def camera_model(robot, name: str) -> PinholeCamera:
    """The pinhole model of the robot's camera ``name`` (intrinsics, pose on the base)."""
    mount = robot.camera(name)
    R_BC, p_BC = robot.camera_pose(name)
    return PinholeCamera.from_fovy(mount.width, mount.height, mount.fovy_deg, R_BC, p_BC)


@dataclass(frozen=True)
class HotSpot:
    """The thermal image's hottest pixel: temperature, pixel (u, v), bearing and target."""

    temperature_c: float
    pixel: tuple[int, int]
    azimuth_deg: float  # left of the base's x axis
    elevation_deg: float  # above the base's xy plane
    marker: str  # the target nearest its line of sight ('' when none is within ``NEAR_M``)
    stamp: float

    def report(self) -> dict:
        """As a mission report's entry."""
        return {
            "thermal_max_c": round(self.temperature_c, 2),
            "pixel": list(self.pixel),
            "bearing_deg": [round(self.azimuth_deg, 1), round(self.elevation_deg, 1)],
            "marker": self.marker,
        }


class Vision:
    """Camera perception of one robot (see the module docstring).

    Args:
        robot: The robot description (its ``cameras``: ``head`` RGB, ``thermal``).
        registry: The site's targets and their tags.
        simulated: The plant's simulated detector (``MarkerDetector``), used instead of the
            head camera when given.
        detector_options: ``TagDetector`` settings.
    """

    def __init__(self, robot, registry: dict[str, MarkerSpec], simulated=None, **detector_options) -> None:
        # a normal to 2° (1σ) is used: the map averages them, weighted, over the approach
        detector_options.setdefault("max_normal_sigma_deg", 2.0)
        self.map = MarkerMap(registry)
        self.simulated = simulated
        names = {c.name for c in robot.cameras}
        self.head = camera_model(robot, "head") if "head" in names else None
        self.thermal = camera_model(robot, "thermal") if "thermal" in names else None
        self.detector = None
        if self.head is not None and registry and simulated is None:
            self.detector = TagDetector(
                self.head, {s.tag_id: s.size_m for s in registry.values()}, **detector_options
            )
        self._wants: dict[str, tuple[float, float]] = {}  # camera → (wanted until, rate)
        self._rates: dict[str, float] = {}  # asked of the I/O
        self._since: dict[str, float] = {}  # wanted since (no frame yet)
        self._sim_due = -math.inf
        self._history: deque = deque(maxlen=400)  # (stamp, q) of the estimate: 1 s at 400 Hz
        self.reasons: dict[str, str] = {}  # per camera: why its last frame gave nothing
        self.hot_spot: HotSpot | None = None
        self.frames = {"head": 0, "thermal": 0}
        self.detect_s = 0.0  # time spent detecting [s]
        self.detections = 0
        # every tag found (stamp, id, centre, normal or None, range): for the evaluation's check
        # against the truth (bounded: about an hour of frames at 2 Hz)
        self.detection_log: deque = deque(maxlen=20000)
        self.now = 0.0

    @property
    def markers(self) -> tuple[str, ...]:
        """The site's targets."""
        return self.map.markers

    # ---------------------------------------------------------------- demand
    def want(self, camera: str, now: float, rate_hz: float = 2.0) -> None:
        """A step needs ``camera``'s frames for the next second, at ``rate_hz``."""
        until, rate = self._wants.get(camera, (-math.inf, 0.0))
        self._wants[camera] = (now + 1.0, max(rate, rate_hz) if until >= now else rate_hz)

    def wanted(self, camera: str, now: float) -> bool:
        """Whether some step wants ``camera`` now."""
        return self._wants.get(camera, (-math.inf, 0.0))[0] >= now

    # ---------------------------------------------------------------- per tick
    def update(self, frame, q: np.ndarray, io) -> None:
        """Handle the tick's frame (its images), ask the I/O for the cameras wanted."""
        now = self.now = frame.stamp
        self._history.append((now, q))
        for name in ("head", "thermal"):
            self._drive(name, now, io)
        for name, image in frame.images.items():
            if name in self.frames:
                self.frames[name] += 1
                self._since.pop(name, None)
                self._on_image(name, image)
        if self.simulated is not None and self.wanted("head", now) and now >= self._sim_due:
            self._sim_due = now + 1.0 / self._wants["head"][1]
            self._simulated_sightings(now, q)

    def _drive(self, name: str, now: float, io) -> None:
        until, rate = self._wants.get(name, (-math.inf, 0.0))
        rate = rate if until >= now and not (name == "head" and self.simulated is not None) else 0.0
        if rate != self._rates.get(name, 0.0):
            set_rate = getattr(io, "set_camera_rate", None)
            if set_rate is not None:
                try:
                    set_rate(name, rate)
                except (KeyError, ValueError) as err:
                    self.reasons[name] = str(err)
            self._rates[name] = rate
            if rate > 0.0:
                self._since.setdefault(name, now)
            else:
                self._since.pop(name, None)
        since = self._since.get(name)
        if since is not None and rate > 0.0 and now - since > 3.0 / rate:
            self.reasons[name] = f"camera '{name}': no frame for {now - since:.1f} s"

    def _pose_at(self, stamp: float) -> np.ndarray | None:
        for t, q in reversed(self._history):
            if t <= stamp + 1e-9:
                return q
        return None

    def _on_image(self, name: str, image) -> None:
        q = self._pose_at(image.stamp)
        if q is None:
            self.reasons[name] = f"camera '{name}': frame older than the estimate's history"
            return
        if name == "thermal":
            self._hot_spot(image, q)
            return
        if self.detector is None:
            return
        import time

        t0 = time.perf_counter()
        found, refused = self.detector.detect(image.pixels)
        self.detect_s += time.perf_counter() - t0
        self.reasons[name] = "; ".join(refused) if refused and not found else ""
        for det in found:
            normal = det.normal_B.copy() if det.normal_known else None
            self.detection_log.append((image.stamp, det.tag_id, det.p_B.copy(), normal, det.range_m))
            marker = self.map.by_tag.get(det.tag_id)
            if marker is None:
                continue
            self.detections += 1
            self.map.add(marker, sighting_of_tag(self.map.specs[marker], det), q, image.stamp)

    def _simulated_sightings(self, now: float, q: np.ndarray) -> None:
        for marker in self.map.markers:
            try:
                seen = self.simulated.detect(marker)
            except ValueError:
                continue
            if seen is None:
                continue
            rng = float(np.linalg.norm(seen.point_B))
            sigma = 0.002 + 0.005 * rng  # the simulated detector's noise
            axis = np.asarray(seen.axis_B, dtype=float)
            sighting = Sighting(
                np.asarray(seen.point_B), sigma**2 * np.eye(3), axis, math.radians(SIM_SIGMA_DEG), rng
            )
            self.detections += 1
            self.map.add(marker, sighting, q, now)

    def _hot_spot(self, image, q: np.ndarray) -> None:
        temp = np.asarray(image.pixels, dtype=float)
        cam = self.thermal
        if temp.shape != (cam.height, cam.width) or not np.isfinite(temp).all():
            self.reasons["thermal"] = (
                f"thermal frame is {temp.shape} (or not finite), expected ({cam.height}, {cam.width})"
            )
            return
        v, u = np.unravel_index(int(np.argmax(temp)), temp.shape)
        ray_C = np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0])
        ray_B = cam.R_BC @ (ray_C / np.linalg.norm(ray_C))
        az = math.degrees(math.atan2(ray_B[1], ray_B[0]))
        el = math.degrees(math.asin(float(np.clip(ray_B[2], -1.0, 1.0))))
        self.hot_spot = HotSpot(
            float(temp[v, u]), (int(u), int(v)), az, el, self._nearest(ray_B, q), image.stamp
        )
        self.reasons["thermal"] = ""

    def _nearest(self, ray_B: np.ndarray, q: np.ndarray) -> str:
        """The tracked target nearest the line of sight from the camera (ahead of it), within ``NEAR_M``."""
        R, best, name = quat_matrix(q[3:7]), NEAR_M, ""
        origin = q[0:3] + R @ self.thermal.p_BC
        for marker, track in self.map.tracks.items():
            to = R.T @ (track.point_W - origin)
            along = float(to @ ray_B)
            off = float(np.linalg.norm(to - along * ray_B))
            if along > 0.0 and off < best:
                best, name = off, marker
        return name

    # ---------------------------------------------------------------- answers
    def locate(self, marker: str, need_axis: bool = True):
        """The target's (point, axis) in the estimated world frame, or None (``why``)."""
        return self.map.locate(marker, self.now, need_axis)

    def why(self, marker: str) -> str:
        """Why the target is not usable now, with the camera's own trouble where it has one."""
        why = self.map.why(marker, self.now)
        camera = self.reasons.get("head", "") if self.simulated is None else ""
        return f"{why} ({camera})" if why and camera else why

    def stats(self) -> dict:
        """Frames handled, detections, the time spent detecting per frame."""
        n = self.frames["head"]
        return {
            "head_frames": n,
            "thermal_frames": self.frames["thermal"],
            "detections": self.detections,
            "refused_sightings": self.map.refused,
            "detect_ms_per_frame": round(1e3 * self.detect_s / n, 2) if n else 0.0,
        }
