"""``RemoteIO``: the robot program's ``RobotIO`` to a ``pronghorn plant`` process over Zenoh.

``read()`` returns the newest frame the plant published, waiting for one newer than the last it
returned: in lockstep up to ``stall_tolerance_s`` (a loaded machine may stall the plant; the
promise is on simulated time), then two control periods at a time; free-running two control
periods (a frame up to two periods late is still fresh).
No frame in that time: ``None``, which the loop counts as missing. ``write()`` publishes the command
with the sequence of the frame it answers.

``now()``, the drivers' clock that frames are judged stale on: free-running the machine's
monotonic clock (the plant's stamps; across machines the clocks must be synchronised, e.g. PTP);
in lockstep the last frame's simulated time, advanced by the wall clock only while frames are
missing, so an outage counts in real seconds and a slow plant does not.

Camera frames (``CameraControl``): ``set_camera_rate`` asks the plant for a camera's frames, which
arrive on ``plant/image`` and go into the next ``SensorFrame``'s ``images``, as a camera driver's
would. ``RemotePerception`` asks the plant's perception queryables (``pronghorn.sim.plant``): the
site's tag registry, and the simulated detector and thermal camera of ``perception.simulated``.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np

from pronghorn.comm.frames import decode_frame, decode_image, encode_command
from pronghorn.comm.messages import MessageError
from pronghorn.comm.session import declare_realtime_publisher, keys, open_session
from pronghorn.perception.markers import MarkerSpec
from pronghorn.perception.ports import Perception
from pronghorn.robot_io import CameraImage, JointCommand, MarkerSighting, SensorFrame

__all__ = ["RemoteIO", "RemotePerception", "connect_plant"]


class RemoteIO:
    """The robot on the far side of ``session`` under ``prefix`` (see the module docstring)."""

    def __init__(
        self,
        session,
        prefix: str,
        n_joints: int,
        control_rate: float,
        lockstep: bool = True,
        stall_tolerance_s: float = 0.5,
    ) -> None:
        self.n_joints, self.lockstep = n_joints, lockstep
        self.period = 1.0 / control_rate
        self.stall_tolerance_s = stall_tolerance_s
        self.k = keys(prefix)
        self._cond = threading.Condition()
        self._latest: tuple[int, SensorFrame] | None = None
        self._returned = 0  # the sequence of the last frame read() returned
        self._missing_since: float | None = None  # monotonic time the frames stopped coming
        self.rejected = 0
        self.last_reason = ""
        # a command's write to the arrival of the frame after it (lockstep: the round trip through
        # the plant, one physics period included; bounded)
        self.latency_s: list[float] = []
        self._t_write: float | None = None
        self.session = session
        self._pub = declare_realtime_publisher(session, self.k["plant/command"])
        self._sub = session.declare_subscriber(self.k["plant/frame"], self._on_frame)
        self._images: dict[str, CameraImage] = {}  # arrived since the last frame read
        self._image_sub = session.declare_subscriber(self.k["plant/image"], self._on_image)
        self._rate_pub = session.declare_publisher(self.k["plant/camera_rate"])

    def set_camera_rate(self, name: str, rate_hz: float) -> None:
        """Ask the plant for camera ``name``'s frames at ``rate_hz`` (0: none)."""
        if not (np.isfinite(rate_hz) and 0.0 <= rate_hz <= 30.0):
            raise ValueError(f"camera rate must be in [0, 30] Hz, got {rate_hz}")
        self._rate_pub.put(json.dumps({"camera": name, "rate_hz": float(rate_hz)}).encode())

    def _on_image(self, sample) -> None:
        try:
            name, image = decode_image(sample.payload.to_bytes())
        except MessageError as err:
            self.rejected += 1
            self.last_reason = str(err)
            return
        with self._cond:
            self._images[name] = image

    def _on_frame(self, sample) -> None:
        try:
            seq, frame = decode_frame(sample.payload.to_bytes(), self.n_joints)
        except MessageError as err:
            self.rejected += 1
            self.last_reason = str(err)
            return
        arrival = time.monotonic()
        with self._cond:
            if self._latest is None or seq > self._latest[0]:
                self._latest = (seq, frame)
                self._cond.notify_all()
        if self._t_write is not None and seq == self._returned + 1 and len(self.latency_s) < 100_000:
            self.latency_s.append(arrival - self._t_write)  # command out -> the next frame in

    def read(self) -> SensorFrame | None:
        """The newest frame, once one newer than the last returned arrives (None: none in time)."""
        timeout = 2.0 * self.period  # a frame up to two periods late is not stale yet
        if self.lockstep and self._missing_since is None:
            timeout = self.stall_tolerance_s
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._latest is None or self._latest[0] <= self._returned:
                left = deadline - time.monotonic()
                if left <= 0.0:
                    if self._missing_since is None:
                        self._missing_since = time.monotonic()
                    return None
                self._cond.wait(left)
            seq, frame = self._latest
            if self._images:  # the camera frames that came since the last read, with this one
                frame.images, self._images = dict(self._images), {}
        self._returned, self._missing_since = seq, None
        return frame

    def write(self, command: JointCommand) -> None:
        """Send the command answering the last frame read."""
        self._t_write = time.monotonic()
        self._pub.put(encode_command(self._returned, command))

    def close(self) -> None:
        """Leave the network."""
        self.session.close()

    def now(self) -> float:
        """The drivers' clock now (see the module docstring)."""
        if not self.lockstep:
            return time.monotonic()
        with self._cond:
            stamp = self._latest[1].stamp if self._latest is not None else 0.0
        missing = 0.0 if self._missing_since is None else time.monotonic() - self._missing_since
        return stamp + missing


class _Markers:
    def __init__(self, session, k, timeout_s: float) -> None:
        self._session, self._k, self.timeout_s = session, k, timeout_s
        raw = json.loads(_ask(session, k["plant/markers"], b"", timeout_s) or b"{}")
        self.registry = {n: MarkerSpec(int(v[0]), float(v[1]), tuple(v[2])) for n, v in raw.items()}
        self.markers = tuple(self.registry)

    def detect(self, marker: str) -> MarkerSighting | None:
        data = _ask(self._session, self._k["plant/detect"], marker.encode(), self.timeout_s)
        if not data or len(data) != 48:
            return None
        v = np.frombuffer(data, dtype="<f8")
        return MarkerSighting(v[0:3].copy(), v[3:6].copy()) if np.all(np.isfinite(v)) else None


class _Thermal:
    def __init__(self, session, k) -> None:
        self._session, self._k = session, k
        self.error = ""

    def max_temperature(self) -> float:
        data = _ask(self._session, self._k["plant/thermal"], b"", 5.0)
        if not data or len(data) != 8:
            self.error = "no reply from the plant's thermal camera"
            return float("nan")
        return float(np.frombuffer(data, dtype="<f8")[0])


def _ask(session, key: str, payload: bytes, timeout_s: float) -> bytes | None:
    for reply in session.get(key, payload=payload, timeout=timeout_s):
        if reply.ok is not None:
            return reply.ok.payload.to_bytes()
    return None


def RemotePerception(session, prefix: str, timeout_s: float = 0.2) -> Perception:  # noqa: N802
    """The plant's marker detector and thermal camera, asked over ``session``."""
    k = keys(prefix)
    markers = _Markers(session, k, timeout_s)
    return Perception(markers, _Thermal(session, k), markers.registry)


def connect_plant(endpoint: str, prefix: str, n_joints: int, control_rate: float, lockstep: bool):
    """(RemoteIO, perception) connected to a plant listening on ``endpoint`` (``io.close()`` leaves)."""
    session = open_session(connect=[endpoint])
    return RemoteIO(session, prefix, n_joints, control_rate, lockstep), RemotePerception(session, prefix)
