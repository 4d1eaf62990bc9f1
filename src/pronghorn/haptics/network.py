"""A haptic device over Zenoh: the device's driver runs in its own process, anywhere on the network.

Robot side, ``NetworkDevice`` (a ``HapticDevice``): subscribes to ``<prefix>/cmd/haptic_pose``
(``pronghorn_msgs/HapticCommand``, CDR) and publishes ``<prefix>/haptic/force``
(``geometry_msgs/WrenchStamped``, device frame). Driver side, ``DeviceLink``: publishes the
device's samples and receives the force to render, so a driver for a Force Dimension sigma.7, a
3D Systems Touch or any device is a loop of ``link.publish(...)`` and ``link.force()`` around the
vendor's SDK, with no pronghorn code to change.

Every received sample is validated (``pronghorn.comm.messages``): malformed, NaN/Inf, a
non-unit quaternion, or a sequence number not above the last accepted one (replayed or
reordered) is dropped and counted in ``rejected`` with the last reason in ``last_error``.

Endpoints: by default the robot listens on ``tcp/127.0.0.1:7448`` and the driver connects to it
(loopback, no router); ``listen``/``connect`` take any Zenoh endpoints, and ``config`` a Zenoh
config file (a router, TLS, user/password).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from pronghorn.comm.messages import (
    MessageError,
    decode_haptic_command,
    decode_wrench,
    encode_haptic_command,
    encode_wrench,
)
from pronghorn.comm.session import open_session
from pronghorn.haptics.device import DeviceState

__all__ = ["NetworkDevice", "DeviceLink", "DEFAULT_ENDPOINT", "accept_sample"]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7448"
POSE_KEY = "cmd/haptic_pose"
FORCE_KEY = "haptic/force"


def accept_sample(payload: bytes, last_seq: int) -> tuple[DeviceState, int]:
    """Decode a ``HapticCommand`` and check its sequence number against the last accepted one.

    Returns the device state and its sequence number.

    Raises:
        MessageError: Malformed, NaN/Inf, a non-unit quaternion, or not numbered above
            ``last_seq`` (replayed or reordered).
    """
    cmd = decode_haptic_command(payload)
    if cmd.seq <= last_seq:
        raise MessageError(f"sequence number {cmd.seq} not above {last_seq}: replayed or reordered")
    return DeviceState(cmd.stamp, cmd.position, cmd.quat_xyzw, cmd.buttons or (False,)), cmd.seq


class NetworkDevice:
    """The robot's end of a networked haptic device.

    Args:
        max_force_n: The device's force limit (the driver tells its operator; the mapping
            never sends more).
        prefix: Key prefix (one robot per prefix).
        listen: Endpoints to listen on (default: loopback ``DEFAULT_ENDPOINT``).
        connect: Endpoints to connect to (e.g. a router).
        config: A Zenoh config file instead of the two above.
        clock: Robot time for the force messages' stamps.
    """

    def __init__(
        self,
        max_force_n: float,
        prefix: str = "pronghorn",
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        config: str | None = None,
        clock=time.monotonic,
    ) -> None:
        if not (np.isfinite(max_force_n) and max_force_n > 0.0):
            raise ValueError("max_force_n must be > 0")
        self.max_force_n = float(max_force_n)
        self.clock = clock
        self.rejected = 0
        self.last_error = ""
        self._lock = threading.Lock()
        self._latest: DeviceState | None = None
        self._seq = -1
        if listen is None and connect is None and config is None:
            listen = [DEFAULT_ENDPOINT]
        self._session = open_session(listen, connect, config)
        self._pub = self._session.declare_publisher(f"{prefix}/{FORCE_KEY}")
        self._sub = self._session.declare_subscriber(f"{prefix}/{POSE_KEY}", self._on_sample)

    def _on_sample(self, sample) -> None:
        try:
            with self._lock:
                self._latest, self._seq = accept_sample(sample.payload.to_bytes(), self._seq)
        except MessageError as err:
            with self._lock:
                self.rejected += 1
                self.last_error = str(err)

    def read(self) -> DeviceState | None:
        """The newest valid sample since the last read, or ``None``."""
        with self._lock:
            out, self._latest = self._latest, None
        return out

    def send_force(self, force_n: np.ndarray) -> None:
        """Publish the force to render (device frame); above ``max_force_n`` is an error."""
        f = np.asarray(force_n, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            raise ValueError("force must be three finite values")
        if np.linalg.norm(f) > self.max_force_n * (1.0 + 1e-9):
            raise ValueError(f"force {np.linalg.norm(f):.2f} N above the device limit {self.max_force_n} N")
        self._pub.put(encode_wrench(float(self.clock()), f))

    def close(self) -> None:
        """Leave the network."""
        self._session.close()


class DeviceLink:
    """The driver's end: publish device samples, receive the force to render."""

    def __init__(
        self,
        prefix: str = "pronghorn",
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        config: str | None = None,
    ) -> None:
        if listen is None and connect is None and config is None:
            connect = [DEFAULT_ENDPOINT]
        self._session = open_session(listen, connect, config)
        self._pub = self._session.declare_publisher(f"{prefix}/{POSE_KEY}")
        self._sub = self._session.declare_subscriber(f"{prefix}/{FORCE_KEY}", self._on_force)
        self._lock = threading.Lock()
        self._force = np.zeros(3)
        self.forces_received = 0
        self._seq = 0

    def _on_force(self, sample) -> None:
        try:
            _, force = decode_wrench(sample.payload.to_bytes())
        except MessageError:
            return
        with self._lock:
            self._force = force
            self.forces_received += 1

    def publish(
        self, position, quat_xyzw=(0.0, 0.0, 0.0, 1.0), buttons=(True,), stamp: float | None = None
    ) -> None:
        """Send one device sample (sequence numbers are added here)."""
        self._seq += 1
        t = time.monotonic() if stamp is None else stamp
        self._pub.put(encode_haptic_command(self._seq, t, position, quat_xyzw, buttons))

    def publish_raw(self, data: bytes) -> None:
        """Send arbitrary bytes on the pose key (tests of the robot's validation)."""
        self._pub.put(data)

    def force(self) -> np.ndarray:
        """The latest force the robot asked to render (device frame) [N]."""
        with self._lock:
            return self._force.copy()

    def close(self) -> None:
        """Leave the network."""
        self._session.close()
