"""``pronghorn robot``: a ``RobotNode`` on Zenoh, paced to wall-clock time.

Subscribes to ``<prefix>/cmd/{velocity,mode,action,estop}`` (``pronghorn_msgs``, CDR) and
``cmd/haptic_pose`` (``pronghorn_msgs/HapticCommand``, used in teleop mode only), with
``NodeConfig.cmd_vel`` ``cmd_vel`` (``geometry_msgs/Twist``, a lease client of its own), answers
lease requests on the queryable ``<prefix>/lease`` (the reply, to the requester only, carries
the lease id), and publishes ``status`` (``pronghorn_msgs/Status``, 10 Hz),
``joint_states`` (``sensor_msgs/JointState``, 100 Hz) and ``odom`` (``nav_msgs/Odometry``,
100 Hz; a simulated robot's truth on ``truth/odom``) — the names of ``pronghorn.topics.TOPICS``
under the prefix — and, while a foot is teleoperated, ``haptic/force``
(``geometry_msgs/WrenchStamped``: the eq. 12 estimate, filtered, scaled and saturated for the
device, 100 Hz); with ``cameras``, ``camera/rgb`` and ``camera/thermal``
(``sensor_msgs/CompressedImage``, PNG, 3 Hz, rendered in their own thread) and the thermal
maximum in the status. Received bytes go to the node's queue and are
decoded and checked in its tick, never in the network thread.
"""

from __future__ import annotations

import json
import signal
import threading
import time

import numpy as np

from pronghorn.comm.messages import _header, encode_odometry, encode_status, encode_wrench, typestore
from pronghorn.comm.session import DEFAULT_ROBOT_ENDPOINT, keys, open_session
from pronghorn.model.description import DEFAULT_ROBOT
from pronghorn.robot.node import RobotNode

__all__ = ["RobotServer"]

JOINT_STATE = "sensor_msgs/msg/JointState"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
FOXGLOVE_RATE_HZ = 50.0  # the state's rate to Foxglove clients


class RobotServer:
    """Serve ``node`` under ``prefix`` until ``stop`` (or ``duration_s`` of robot time)."""

    def __init__(
        self,
        node: RobotNode,
        prefix: str = f"pronghorn/{DEFAULT_ROBOT}",
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        config: str | None = None,
        realtime: float = 1.0,
        recorder=None,
        cameras=None,
        scene: list[dict] | None = None,
        truth=None,
        foxglove=None,
    ) -> None:
        if not (realtime >= 0.0 and np.isfinite(realtime)):
            raise ValueError("realtime must be >= 0 (0: as fast as possible)")
        if listen is None and connect is None and config is None:
            listen = [DEFAULT_ROBOT_ENDPOINT]
        self.node, self.realtime, self.recorder = node, realtime, recorder
        self.foxglove = foxglove  # a FoxgloveBridge (``--foxglove PORT``) or None
        self.k = keys(prefix)
        self._session = open_session(listen, connect, config)
        self._subs = [
            self._session.declare_subscriber(self.k[f"cmd/{kind}"], self._on(kind))
            for kind in ("velocity", "mode", "action", "estop")
        ]
        self._haptic_sub = self._session.declare_subscriber(
            self.k["cmd/haptic_pose"], lambda sample: self.node.submit_haptic(sample.payload.to_bytes())
        )
        self._cmd_vel_sub = None
        if node.cmd_vel_enabled:
            self._cmd_vel_sub = self._session.declare_subscriber(
                self.k["cmd_vel"], lambda sample: self.node.submit_cmd_vel(sample.payload.to_bytes())
            )
        self._lease_q = self._session.declare_queryable(self.k["lease"], self._on_lease)
        # a simulated robot's truth () -> (q, v), published on truth/odom beside the estimate
        self.truth = truth
        self._scene_q = None  # the world's geometry, where this process has one (else the plant's)
        if scene is not None:
            data = json.dumps(scene).encode()
            self._scene_q = self._session.declare_queryable(
                self.k["scene"], lambda q: q.reply(self.k["scene"], data)
            )
        self._force_pub = self._session.declare_publisher(self.k["haptic/force"])
        self._pub = {
            name: self._session.declare_publisher(self.k[name])
            for name in ("state/status", "state/joints", "state/base", "truth/base")
        }
        self._stop = threading.Event()
        self.wall_start = 0.0
        self.cameras = cameras  # a camera driver (the simulated ``sim.cameras.Cameras``) or None
        if cameras is not None:
            self._cam_pub = {
                name: self._session.declare_publisher(self.k[f"camera/{name}"]) for name in ("rgb", "thermal")
            }
            cameras.publish = self._publish_frame
            cameras.start()

    def _on(self, kind: str):
        def callback(sample) -> None:
            self.node.submit(kind, sample.payload.to_bytes())

        return callback

    def _on_lease(self, query) -> None:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        ok, reply = self.node.lease(payload)
        query.reply(self.k["lease"], (("ok:" if ok else "refused:") + reply).encode())

    def stop(self) -> None:
        """Make ``run`` return after the current tick."""
        self._stop.set()

    def run(self, duration_s: float | None = None) -> None:
        """Tick, publish and pace until ``stop`` or ``duration_s`` of robot time."""
        node = self.node
        rate = node.cfg.control_rate
        t0 = time.perf_counter()
        self.wall_start = time.time()
        n = 0
        fox_every = max(1, int(rate / FOXGLOVE_RATE_HZ))
        while not self._stop.is_set():
            wall_ns = time.time_ns()
            node.tick()
            n += 1
            if self.foxglove is not None and n % fox_every == 0:
                self.foxglove.offer(node, wall_ns, self.truth() if self.truth is not None else None)
            if n % int(rate / 100) == 0:
                self._publish_state()
                if self.node.teleop.mode.state == "manipulate":
                    self._force_pub.put(encode_wrench(self.node.clock(), self.node.teleop.device.force))
            if n % int(rate / 10) == 0:
                self._pub["state/status"].put(_status_bytes(node))
            if self.recorder is not None:
                self.recorder.write_node(node)
            if self.cameras is not None and n % int(rate / self.cameras.params.rate_hz) == 0:
                self.cameras.offer_now()
            if duration_s is not None and n / rate >= duration_s:
                break
            if self.realtime > 0.0:
                ahead = t0 + n / (rate * self.realtime) - time.perf_counter()
                if ahead > 0:
                    time.sleep(ahead)

    def _publish_state(self) -> None:
        ts = typestore()
        T = ts.types
        q, v = self.node.estimated_state()  # the estimate, never the simulator's truth
        stamp = self.node.clock()
        header = _header(ts, stamp, "world")
        names = list(self.node.robot.joint_names)
        js = T[JOINT_STATE](
            header=header,
            name=names,
            position=q[7:].copy(),
            velocity=v[6:].copy(),
            effort=self.node.tau.copy(),
        )
        self._pub["state/joints"].put(bytes(ts.serialize_cdr(js, JOINT_STATE)))
        self._pub["state/base"].put(encode_odometry(ts, header, q, v))
        if self.truth is not None:
            self._pub["truth/base"].put(encode_odometry(ts, header, *self.truth()))

    def _publish_frame(self, rgb_png: bytes, thermal_png: bytes, thermal_max_c: float) -> None:
        ts = typestore()
        T = ts.types
        self.node.thermal_max_c = thermal_max_c
        self.node.thermal_stamp = self.node.clock()
        for name, data in (("rgb", rgb_png), ("thermal", thermal_png)):
            stamp = self.node.clock()
            msg = T[COMPRESSED](
                header=_header(ts, stamp, f"camera_{name}"),
                format="png",
                data=np.frombuffer(data, dtype=np.uint8),
            )
            cdr = bytes(ts.serialize_cdr(msg, COMPRESSED))
            self._cam_pub[name].put(cdr)
            if self.recorder is not None:  # buffered; written by the control loop's write_node
                self.recorder.offer_frame(name, data, stamp)
            if self.foxglove is not None:  # the same message, not encoded again
                self.foxglove.offer_frame(name, cdr)

    def close(self) -> None:
        """Stop the cameras and leave the network."""
        if self.cameras is not None:
            self.cameras.stop()
        if self.foxglove is not None:
            self.foxglove.close()
        self._session.close()


def _status_bytes(node: RobotNode) -> bytes:
    return encode_status(node.clock(), **node.status())


def serve_forever(server: RobotServer, duration_s: float | None) -> None:
    """Run until SIGINT/SIGTERM (or the duration), then close."""

    def stop(*_):
        server.stop()

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    try:
        server.run(duration_s)
    finally:
        server.close()
