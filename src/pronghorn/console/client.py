"""The operator's end of the link, scriptable: what the web console does, from Python.

``ConsoleClient`` holds the lease (acquire or explicit takeover, keepalives at 5 Hz from a
background thread, release), sends commands stamped with the wall clock and a sequence number,
and keeps the robot's latest ``Status`` and when it arrived (``link``: connected, or stale once
it is older than ``STALE_AFTER_S``). A lease request is a Zenoh query to ``<prefix>/lease``
whose reply reaches this client only.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from pronghorn.comm.messages import (
    MessageError,
    decode_status,
    decode_wrench,
    encode_command,
    encode_haptic_command,
    typestore,
)
from pronghorn.comm.session import DEFAULT_ROBOT_ENDPOINT, declare_command_publisher, keys, open_session
from pronghorn.model.description import DEFAULT_ROBOT

__all__ = ["ConsoleClient", "LeaseRefused", "STALE_AFTER_S"]

# the link is "stale" once the robot's last status (published at 10 Hz) is older than this [s]
STALE_AFTER_S = 0.5


class LeaseRefused(RuntimeError):
    """The robot refused a lease request (the reason is the message)."""


class ConsoleClient:
    """One operator console.

    Args:
        name: This console's client name (unique per operator).
        prefix: The robot's key prefix.
        connect: Endpoints (default: the robot's loopback endpoint).
        config: A Zenoh config file instead.
        token: Access token for acquire/takeover when the robot requires one.
    """

    def __init__(
        self,
        name: str = "console",
        prefix: str = f"pronghorn/{DEFAULT_ROBOT}",
        connect: list[str] | None = None,
        listen: list[str] | None = None,
        config: str | None = None,
        token: str = "",
    ) -> None:
        if not name or len(name) > 64:
            raise ValueError("client name must be 1 to 64 characters")
        if connect is None and listen is None and config is None:
            connect = [DEFAULT_ROBOT_ENDPOINT]
        self.name, self.token, self.lease_id = name, token, ""
        self.k = keys(prefix)
        self._session = open_session(listen, connect, config)
        self._haptic_pub = self._session.declare_publisher(self.k["cmd/haptic_pose"])
        self._haptic_seq = 0
        self.force = np.zeros(3)
        self._force_sub = self._session.declare_subscriber(self.k["haptic/force"], self._on_force)
        self.frames: dict[str, bytes] = {}
        self.joints: tuple[list[str], np.ndarray] | None = None  # joint_states: names, positions
        self.base_pose: np.ndarray | None = None  # odom (the estimate): x y z qx qy qz qw
        self.true_pose: np.ndarray | None = None  # truth/odom (a simulated robot's truth), same layout
        self._state_subs = [
            self._session.declare_subscriber(self.k["state/joints"], self._on_joints),
            self._session.declare_subscriber(self.k["state/base"], self._on_pose("base_pose")),
            self._session.declare_subscriber(self.k["truth/base"], self._on_pose("true_pose")),
        ]
        self._cam_subs = [
            self._session.declare_subscriber(self.k[f"camera/{name}"], self._on_frame(name))
            for name in ("rgb", "thermal")
        ]
        self._pubs = {
            kind: declare_command_publisher(self._session, self.k[f"cmd/{kind}"], stream=kind == "velocity")
            for kind in ("velocity", "mode", "action", "estop")
        }
        self._status: dict | None = None
        self._status_t = 0.0  # when the last status arrived (self.clock); 0: none yet
        self.clock = time.monotonic  # the arrival clock (a test may replace it)
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)  # notified at each status
        self._seq = int(time.time() * 1000)  # increasing across restarts of this console
        self._sub = self._session.declare_subscriber(self.k["state/status"], self._on_status)
        self._quit = threading.Event()
        self._keeper: threading.Thread | None = None

    # ---------------------------------------------------------------- lease
    def acquire(self, takeover: bool = False, timeout_s: float = 2.0) -> str:
        """Acquire (or take over) the lease and keep it alive; returns the lease id."""
        reply = self._lease("takeover" if takeover else "acquire", self.token, timeout_s)
        self.lease_id = reply
        if self._keeper is None:
            self._quit.clear()
            self._keeper = threading.Thread(target=self._keepalive, daemon=True)
            self._keeper.start()
        return reply

    def release(self, watch: bool = True) -> None:
        """Give the lease back; keep *watching* (presence beats, no authority) unless ``watch`` is False.

        A mission handed over this way goes on while the beats arrive, and applies its
        ``on_link_lost`` policy when they stop.
        """
        if not watch:
            self._quit.set()
            if self._keeper is not None:
                self._keeper.join(timeout=1.0)
                self._keeper = None
        lease, self.lease_id = self.lease_id, ""
        if lease:
            self._lease("release", lease, 2.0)

    def _lease(self, op: str, lease: str, timeout_s: float) -> str:
        data = encode_command("lease", self.name, lease, self._next(), time.time(), op=op)
        for reply in self._session.get(self.k["lease"], payload=data, timeout=timeout_s):
            if reply.ok is None:
                continue
            text = reply.ok.payload.to_bytes().decode()
            if text.startswith("ok:"):
                return text[3:]
            raise LeaseRefused(text.removeprefix("refused:"))
        raise LeaseRefused(f"no reply from the robot on '{self.k['lease']}' within {timeout_s} s")

    def _keepalive(self) -> None:
        while not self._quit.wait(0.2):  # 5 Hz: keepalives with the lease, watch beats without
            try:
                if self.lease_id:
                    self._lease("keepalive", self.lease_id, 1.0)
                else:
                    self._lease("watch", self.token, 1.0)
            except LeaseRefused:
                pass  # the status shows who holds the lease

    # ---------------------------------------------------------------- commands
    def velocity(self, vx: float, vy: float = 0.0, wz: float = 0.0, expiry_s: float = 0.5) -> None:
        """Base velocity (base yaw frame); repeat it faster than ``expiry_s``."""
        self._send("velocity", velocity=(vx, vy, wz), expiry_s=expiry_s)

    def mode(self, mode: str) -> None:
        """Autonomous | semi | teleop."""
        self._send("mode", mode=mode)

    def action(self, name: str, argument: str = "", value: float = 0.0) -> None:
        """Gait (argument), mu (value), base_height (value), mission, pause, resume."""
        self._send("action", name=name, argument=argument, value=value)

    def estop(self, category: int = 1) -> None:
        """Trigger a latched E-stop (needs no lease)."""
        self._send("estop", category=category, reset=False)

    def reset(self) -> None:
        """Reset the E-stop (needs the lease and fresh keepalives)."""
        self._send("estop", category=1, reset=True)

    def haptic(self, position, quat_xyzw=(0.0, 0.0, 0.0, 1.0), engaged: bool = True) -> None:
        """A haptic device sample (device frame; button 0 engages) for a teleoperated foot."""
        with self._lock:  # numbered and sent in one step: the web console calls it from several threads
            self._haptic_seq += 1
            data = encode_haptic_command(self._haptic_seq, time.time(), position, quat_xyzw, [engaged])
            self._haptic_pub.put(data)

    def _on_frame(self, name: str):
        def callback(sample) -> None:
            try:
                msg = typestore().deserialize_cdr(
                    sample.payload.to_bytes(), "sensor_msgs/msg/CompressedImage"
                )
            except Exception:  # a malformed frame is dropped
                return
            self.frames[name] = bytes(msg.data)

        return callback

    def _on_joints(self, sample) -> None:
        try:
            msg = typestore().deserialize_cdr(sample.payload.to_bytes(), "sensor_msgs/msg/JointState")
        except Exception:  # a malformed message is dropped
            return
        self.joints = (list(msg.name), np.asarray(msg.position, dtype=float))

    def _on_pose(self, attribute: str):
        """A callback that keeps an Odometry message's pose as ``attribute``."""

        def callback(sample) -> None:
            try:
                msg = typestore().deserialize_cdr(sample.payload.to_bytes(), "nav_msgs/msg/Odometry")
            except Exception:
                return
            p, o = msg.pose.pose.position, msg.pose.pose.orientation
            setattr(self, attribute, np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w]))

        return callback

    def _on_force(self, sample) -> None:
        try:
            _, force = decode_wrench(sample.payload.to_bytes())
        except MessageError:
            return
        self.force = force

    def _send(self, kind: str, **fields) -> None:
        data = encode_command(kind, self.name, self.lease_id, self._next(), time.time(), **fields)
        self._pubs[kind].put(data)

    def _next(self) -> int:
        with self._lock:
            self._seq += 1
            return self._seq

    # ---------------------------------------------------------------- status
    def _on_status(self, sample) -> None:
        try:
            status = decode_status(sample.payload.to_bytes())
        except MessageError:
            return
        with self._lock:
            self._status, self._status_t = status, self.clock()
            self._arrived.notify_all()

    def wait_status(self, timeout_s: float) -> bool:
        """Block until the next status arrives (True) or ``timeout_s`` passes (False)."""
        with self._arrived:
            return self._arrived.wait(timeout_s)

    def link(self) -> tuple[str, float | None]:
        """The link as the last status's arrival shows it, and that status's age [s] (None before one).

        ``connected`` while the last status is at most ``STALE_AFTER_S`` old, ``stale`` after that
        (the robot, or the network to it, went silent: ``status()`` still returns the last one),
        ``no robot yet`` before the first.
        """
        with self._lock:
            arrived = self._status_t if self._status is not None else None
        if arrived is None:
            return "no robot yet", None
        age = max(0.0, self.clock() - arrived)
        return ("stale" if age > STALE_AFTER_S else "connected"), age

    def scene(self, timeout_s: float = 2.0) -> list[dict]:
        """The robot's world geometry (``scene`` queryable): boxes, cylinders, spheres (JSON)."""
        import json

        for reply in self._session.get(self.k["scene"], timeout=timeout_s):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
        raise TimeoutError(f"no reply from the robot on '{self.k['scene']}' within {timeout_s} s")

    def status(self, timeout_s: float = 2.0) -> dict:
        """The robot's latest status (waits up to ``timeout_s`` for a first one)."""
        end = time.time() + timeout_s
        while True:
            with self._lock:
                if self._status is not None:
                    return dict(self._status)
            if time.time() > end:
                raise TimeoutError(f"no status from the robot on '{self.k['state/status']}'")
            time.sleep(0.02)

    def wait_for(self, predicate, timeout_s: float = 5.0) -> tuple[dict, float]:
        """Wait until ``predicate(status)`` holds; returns (status, seconds waited)."""
        t0 = time.time()
        last_t = 0.0
        while time.time() - t0 < timeout_s:
            with self._lock:
                status, t = self._status, self._status_t
            if status is not None and t != last_t:
                last_t = t
                if predicate(status):
                    return dict(status), time.time() - t0
            time.sleep(0.005)
        raise TimeoutError("condition not met within timeout")

    def close(self) -> None:
        """Release the lease if held and leave the network."""
        try:
            self.release(watch=False)
        except LeaseRefused:
            pass
        self._session.close()
