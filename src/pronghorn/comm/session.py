"""Zenoh sessions and the key expressions of one robot.

On one machine the robot listens on loopback and consoles connect to it (no router); across
machines both connect to a Zenoh router, or take a Zenoh config file (TLS, user/password: the
transport's authentication). Multicast scouting is off unless a config file says otherwise.
"""

from __future__ import annotations

import json

__all__ = [
    "open_session",
    "keys",
    "declare_realtime_publisher",
    "declare_command_publisher",
    "DEFAULT_ROBOT_ENDPOINT",
]

DEFAULT_ROBOT_ENDPOINT = "tcp/127.0.0.1:7447"


def open_session(
    listen: list[str] | None = None, connect: list[str] | None = None, config: str | None = None
):
    """A Zenoh session: a config file, or explicit listen/connect endpoints."""
    import zenoh

    conf = zenoh.Config.from_file(config) if config else zenoh.Config()
    if not config:
        conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    return zenoh.open(conf)


def declare_realtime_publisher(session, key: str):
    """A publisher for the control loop's traffic: real-time priority, sent at once (not batched)."""
    import zenoh

    return session.declare_publisher(key, priority=zenoh.Priority.REAL_TIME, express=True)


def declare_command_publisher(session, key: str, stream: bool = False):
    """A publisher for operator commands.

    A command sent once (a mode, an action, an E-stop) must arrive, so its publisher blocks on a
    full queue where Zenoh's default drops; a ``stream`` (re-sent, expiring: the velocity) drops.
    """
    import zenoh

    cc = zenoh.CongestionControl.DROP if stream else zenoh.CongestionControl.BLOCK
    return session.declare_publisher(key, congestion_control=cc)


def keys(prefix: str) -> dict[str, str]:
    """Every key expression of a robot under ``prefix`` (``pronghorn/<robot name>``)."""
    if not prefix or prefix.endswith("/") or any(c in prefix for c in "*$?# "):
        raise ValueError(f"bad key prefix '{prefix}'")
    k = {
        f"cmd/{kind}": f"{prefix}/cmd/{kind}"
        for kind in ("velocity", "mode", "action", "estop", "haptic_pose")
    }
    k.update(
        {
            "lease": f"{prefix}/lease",  # queryable: LeaseRequest in, the lease id (or why not) back
            "scene": f"{prefix}/scene",  # queryable: the world's static geometry (JSON) for the 3D view
            # the state topics: ``<prefix>`` + their name in ``pronghorn.topics.TOPICS`` (the
            # Foxglove server's and the recordings'), as zenoh-bridge-ros2dds maps a ROS 2 topic
            # ``/<prefix>/odom`` to the key ``<prefix>/odom``
            "state/status": f"{prefix}/status",
            "state/joints": f"{prefix}/joint_states",
            "state/base": f"{prefix}/odom",
            # the simulator's true base pose, published only by a simulated robot, never by the
            # robot program (a viewer's or a scripted operator's eyes on the scene)
            "truth/base": f"{prefix}/truth/odom",
            # geometry_msgs/Twist in, from standard tools (teleop_twist_joy, Nav2), under the lease
            "cmd_vel": f"{prefix}/cmd_vel",
            # the hardware seam on the wire (``pronghorn plant`` <-> ``pronghorn robot --io``)
            "plant/frame": f"{prefix}/plant/frame",
            "plant/command": f"{prefix}/plant/command",
            "plant/markers": f"{prefix}/plant/markers",  # queryables of the plant's perception
            "plant/detect": f"{prefix}/plant/detect",
            "plant/thermal": f"{prefix}/plant/thermal",
            "plant/camera_rate": f"{prefix}/plant/camera_rate",  # {"camera", "rate_hz"} (JSON)
            "plant/image": f"{prefix}/plant/image",  # a camera's frame (``comm.frames``)
            "haptic/force": f"{prefix}/haptic/force",  # eq. 12 estimate to render (device frame)
            "camera/rgb": f"{prefix}/camera/rgb",
            "camera/thermal": f"{prefix}/camera/thermal",
        }
    )
    return k
