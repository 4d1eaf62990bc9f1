"""A Foxglove WebSocket server in the robot program (``pronghorn robot --foxglove PORT``).

Built on ``foxglove-sdk`` (its Rust server; the Foxglove WebSocket protocol): open Foxglove on
``ws://HOST:PORT`` and the robot is drawn in 3D from ``/robot_description`` and the tf tree,
with its joints, odometry, status, diagnostics and cameras. The topics and their ROS 2 types
are ``pronghorn.comm.topics.TOPICS`` (CDR, ``ros2msg`` schemas), the same as in a recording.

The control thread only hands a snapshot of the state to the bridge (``offer``: a few copies,
no encoding); a thread of the bridge encodes and sends it, so publishing costs the tick no
encoding time. ``/tf_static`` and ``/robot_description`` are sent again whenever a client
subscribes to them (the WebSocket protocol has no latched topics).

With ``on_cmd_vel`` the server lets clients publish (``clientPublish``): what a client sends on
``/cmd_vel`` (``geometry_msgs/Twist``, CDR or JSON: Foxglove's Teleop panel) goes to it, bytes
and encoding unchanged, to be checked by the robot like any command; messages on other
topics are counted in ``ignored`` and dropped.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from pronghorn.comm.messages import encode_status
from pronghorn.comm.topics import (
    TOPICS,
    encode_diagnostics,
    encode_joint_state,
    encode_markers,
    encode_odom,
    encode_string,
    encode_tf,
    msgdef,
)
from pronghorn.model.link_tree import LinkTree

__all__ = ["FoxgloveBridge"]

_ON_SUBSCRIBE = ("/tf_static", "/robot_description")


class FoxgloveBridge:
    """Serve the robot's state to Foxglove clients on ``host:port`` (0: any free port).

    Args:
        robot: The ``RobotDescription`` (its URDF and joint names).
        host, port: Where to listen.
        world: The world frame's name.
        on_cmd_vel: ``(payload, encoding)`` for each message a client publishes on ``/cmd_vel``
            (from a server thread), e.g. ``RobotNode.submit_cmd_vel``; None: clients cannot publish.
    """

    def __init__(
        self, robot, host: str = "127.0.0.1", port: int = 8765, world: str = "world", on_cmd_vel=None
    ) -> None:
        import foxglove
        from foxglove.websocket import Capability

        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ValueError(f"--foxglove port must be in [0, 65535], got {port!r}")
        self.robot, self.world = robot, world
        self.tree = LinkTree(robot, world)
        self._static = self.tree.static_transforms()
        self._urdf = self.tree.urdf
        self._names = list(robot.joint_names)
        self._ctx = foxglove.Context()
        self._channels = {
            name: foxglove.Channel(
                name,
                schema=foxglove.Schema(name=t.type, encoding="ros2msg", data=msgdef(t.type)),
                message_encoding="cdr",
                context=self._ctx,
            )
            for name, t in TOPICS.items()
            if not t.input
        }
        self._resend = threading.Event()
        self._resend.set()
        self._cmd_vel = on_cmd_vel
        self._advertised: dict[tuple[int, int], str] = {}  # (client, its channel) -> encoding
        self.received = 0  # /cmd_vel messages handed on
        self.ignored = 0  # client messages on other topics
        bridge = self

        class Listener(foxglove.ServerListener):
            def on_subscribe(self, client, channel) -> None:  # a server thread: flag it only
                if channel.topic in _ON_SUBSCRIBE:
                    bridge._resend.set()

            def on_client_advertise(self, client, channel) -> None:
                if channel.topic == "/cmd_vel":
                    bridge._advertised[(client.id, channel.id)] = channel.encoding

            def on_client_unadvertise(self, client, client_channel_id) -> None:
                bridge._advertised.pop((client.id, client_channel_id), None)

            def on_message_data(self, client, client_channel_id, data) -> None:
                encoding = bridge._advertised.get((client.id, client_channel_id))
                if encoding is None or bridge._cmd_vel is None:
                    bridge.ignored += 1
                    return
                bridge.received += 1
                bridge._cmd_vel(bytes(data), encoding)

        self._server = foxglove.start_server(
            name=f"pronghorn {robot.name}",
            host=host,
            port=port,
            context=self._ctx,
            server_listener=Listener(),
            capabilities=[Capability.ClientPublish] if on_cmd_vel is not None else [],
            supported_encodings=["cdr", "json"] if on_cmd_vel is not None else ["cdr"],
        )
        self.port = self._server.port
        self.sent = 0  # state snapshots sent
        self._slot = None  # the latest snapshot not yet sent (older ones are dropped)
        self._cv = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="foxglove-bridge", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ the control thread
    def offer(self, node, wall_ns: int, truth=None) -> None:
        """Hand this tick's state to the sender (the control thread; copies only).

        Args:
            node: The ``RobotNode`` (its estimate, joints, torques, status).
            wall_ns: The tick's wall-clock time [ns] (the messages' log time).
            truth: A simulated robot's true ``(q, v)``, or None.
        """
        q, v = node.estimated_state()
        snap = (
            node.clock(),
            wall_ns,
            np.array(q, dtype=float),
            np.array(v, dtype=float),
            np.array(node.tau, dtype=float),
            node.status(),
            int(node.qp_failures),
            int(node.safety.stale_frames),
            None if truth is None else tuple(np.array(x, dtype=float) for x in truth),
            *_markers(node),
        )
        with self._cv:
            self._slot = snap
            self._cv.notify()

    # ------------------------------------------------------------------ the bridge's thread
    def _run(self) -> None:
        while True:
            with self._cv:
                while self._slot is None and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                snap, self._slot = self._slot, None
            try:
                self._send(*snap)
            except Exception as exc:  # a bad snapshot must not end the bridge
                print(f"pronghorn robot: foxglove bridge: {type(exc).__name__}: {exc}", flush=True)

    def _log(self, topic: str, data: bytes, wall_ns: int) -> None:
        self._channels[topic].log(data, log_time=wall_ns)

    def _send(
        self, stamp, wall_ns, q, v, tau, status, qp_failures, stale, truth, contacts, footholds
    ) -> None:
        if self._resend.is_set():
            self._resend.clear()
            self._log("/robot_description", encode_string(self._urdf), wall_ns)
            self._log("/tf_static", encode_tf(stamp, self._static), wall_ns)
        root = self.tree.root
        self._log("/tf", encode_tf(stamp, self.tree.transforms(q[0:7], q[7:])), wall_ns)
        self._log("/joint_states", encode_joint_state(stamp, self._names, q[7:], v[6:], tau), wall_ns)
        self._log("/odom", encode_odom(stamp, q, v, self.world, root), wall_ns)
        if truth is not None:
            self._log("/truth/odom", encode_odom(stamp, truth[0], truth[1], self.world, root), wall_ns)
        self._log("/status", encode_status(stamp, **status), wall_ns)
        self._log("/diagnostics", encode_diagnostics(stamp, status, qp_failures, stale), wall_ns)
        self._log("/markers", encode_markers(stamp, self.world, contacts, footholds), wall_ns)
        self.sent += 1

    def offer_frame(self, name: str, cdr: bytes) -> None:
        """A camera frame (``rgb`` or ``thermal``) from the camera thread.

        ``cdr``: the ``sensor_msgs/CompressedImage`` the robot publishes on its link, as it is.
        """
        self._log(f"/camera/{name}", cdr, time.time_ns())

    def close(self) -> None:
        """Stop the sender and the server."""
        with self._cv:
            self._closed = True
            self._cv.notify()
        self._thread.join(timeout=2.0)
        self._server.stop()


def _markers(node) -> tuple[list, list]:
    """(contacts, footholds) for ``encode_markers``, from the control thread.

    Each active contact's point and the QP's force on it (λ*, world); each swinging foot's
    planned foothold (the planner's, while it walks).
    """
    ctrl, kin = node.body.ctrl, node.body.kin
    names = list(ctrl.contact_names)
    lam = np.asarray(ctrl.contact_forces, dtype=float)
    contacts = []
    if lam.shape == (3 * len(names),):
        for i, name in enumerate(names):
            contacts.append(
                (name, np.array(kin.frame_pose(name)[0], dtype=float), lam[3 * i : 3 * i + 3].copy())
            )
    planner = node.planner
    walking = not (node.prone.active or node.teleop.active)
    footholds = [
        (leg, np.array(p, dtype=float))
        for leg, p in planner.footholds.items()
        if walking and not planner.stance[leg]
    ]
    return contacts, footholds
