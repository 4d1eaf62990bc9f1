"""The hardware seam: what the robot program reads from its robot and writes to it.

The robot program (``pronghorn.robot``, ``modes``, ``autonomy``, ``safety``, ``planning``,
``estimation``) sees its robot only through one ``RobotIO``:

- ``read() -> SensorFrame``: the drivers' latest sample (stamp; joint positions, velocities and
  measured torques; the IMU's angular velocity and specific force, and its orientation where the
  hardware gives one);
- ``write(JointCommand)``: torques, plus optional joint references and gains for drives that
  close a joint PD loop themselves (as Unitree's and ANYbotics' low-level interfaces do);

and ``now()``, the drivers' clock, against which a frame's stamp is judged stale. The control time
is the frames' stamps (simulated time in a simulation paced at any rate), so the program's own
clock for commands and leases may differ from it.

Implementations: ``pronghorn.sim.io.SimIO`` (MuJoCo in process), ``pronghorn.robot.remote.RemoteIO``
(a ``pronghorn plant`` process over Zenoh), and a hardware driver (the same two calls).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

__all__ = [
    "CameraControl",
    "CameraImage",
    "JointCommand",
    "Lockstep",
    "RobotIO",
    "SensorFrame",
    "MOCAP_SIZE",
    "MarkerDetector",
    "MarkerSighting",
    "ThermalCamera",
]

MOCAP_SIZE = 13  # base pose [p (3), quat x y z w (4)] and twist [v_B (3), ω_B (3)]


def _vec(value, n: int, name: str) -> np.ndarray:
    """A finite float vector of length n, or ValueError naming ``name``."""
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers") from None
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} values, got {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has a non-finite value")
    return a


@dataclass(frozen=True)
class CameraImage:
    """One camera frame: when it was exposed (the drivers' clock [s]) and its pixels.

    An RGB camera gives ``height × width × 3`` uint8; a radiometric thermal camera ``height ×
    width`` float temperatures [°C].
    """

    stamp: float
    pixels: np.ndarray


@dataclass
class SensorFrame:
    """One sample of the robot's sensors, in the robot description's joint order.

    ``stamp`` is the drivers' clock [s] (simulated time in lockstep, the machine's monotonic clock
    on wall time). ``acc`` is the IMU's specific force and ``gyro`` its angular velocity, both in
    the IMU frame (aligned with the base). ``quat`` is the IMU's orientation (x y z w) where the
    hardware estimates one. ``mocap`` is a motion-capture system's base pose and twist
    (``MOCAP_SIZE`` values: p, quat x y z w, v_B, ω_B): a lab setup, used by the controller
    scenarios that test the whole-body controller on a perfectly known state. ``images`` holds
    the camera frames that arrived since the last sample, by camera name (the robot description's
    ``cameras``).
    """

    stamp: float
    q_j: np.ndarray
    qd_j: np.ndarray
    tau_j: np.ndarray
    gyro: np.ndarray
    acc: np.ndarray
    quat: np.ndarray | None = None
    mocap: np.ndarray | None = None
    images: dict[str, CameraImage] = field(default_factory=dict)

    def validate(self, n_joints: int) -> None:
        """Raise ValueError (one line) on a wrong size or a non-finite value."""
        if not np.isfinite(self.stamp):
            raise ValueError("sensor frame stamp is not finite")
        for name in ("q_j", "qd_j", "tau_j"):
            _vec(getattr(self, name), n_joints, name)
        _vec(self.gyro, 3, "gyro")
        _vec(self.acc, 3, "acc")
        if self.quat is not None:
            q = _vec(self.quat, 4, "quat")
            if abs(np.linalg.norm(q) - 1.0) > 1e-3:
                raise ValueError("quat is not a unit quaternion")
        if self.mocap is not None:
            _vec(self.mocap, MOCAP_SIZE, "mocap")


@dataclass
class JointCommand:
    """What the robot program asks of the drives for the next period.

    Each drive applies ``tau + kp (q_d - q) + kd (qd_d - q̇)`` (the PD part only where ``kp``/``kd``
    are given, closed at the drive's own rate), saturated at its effort limit.
    """

    tau: np.ndarray
    q_d: np.ndarray | None = None
    qd_d: np.ndarray | None = None
    kp: np.ndarray | None = None
    kd: np.ndarray | None = None

    @property
    def has_pd(self) -> bool:
        """Whether the drives close a PD loop on top of the torque."""
        return self.kp is not None or self.kd is not None

    def validate(self, n_joints: int) -> None:
        """Raise ValueError (one line) on a wrong size, a non-finite value or a negative gain."""
        _vec(self.tau, n_joints, "tau")
        if (self.kp is None) != (self.q_d is None) or (self.kd is None) != (self.qd_d is None):
            raise ValueError("a joint command gives kp with q_d and kd with qd_d")
        for name in ("q_d", "qd_d", "kp", "kd"):
            value = getattr(self, name)
            if value is not None:
                a = _vec(value, n_joints, name)
                if name in ("kp", "kd") and np.any(a < 0.0):
                    raise ValueError(f"{name} must be >= 0")

    def torque(self, q_j: np.ndarray, qd_j: np.ndarray) -> np.ndarray:
        """The torque a drive applies at the joint state (q_j, qd_j), before saturation."""
        tau = np.asarray(self.tau, dtype=float)
        if self.kp is not None:
            tau = tau + self.kp * (self.q_d - q_j)
        if self.kd is not None:
            tau = tau + self.kd * (self.qd_d - qd_j)
        return tau


class RobotIO(Protocol):
    """The seam between the robot program and a robot (simulated or real)."""

    def read(self) -> SensorFrame | None:
        """The latest sensor frame (None: no frame arrived in time)."""

    def write(self, command: JointCommand) -> None:
        """Send the joint command for the next control period."""

    def now(self) -> float:
        """The drivers' clock now [s]: what a frame's stamp is compared with to judge its age."""


class Lockstep(Protocol):
    """A ``RobotIO`` whose robot waits for each command when ``lockstep`` (a simulation it steps).

    A late tick delays the robot's time with it, so a missed deadline is counted only. A
    ``RobotIO`` without the attribute is a robot that runs on (hardware): misses stop it.
    """

    lockstep: bool


class CameraControl(Protocol):
    """A ``RobotIO`` whose cameras deliver frames on demand (a simulation renders only then)."""

    def set_camera_rate(self, name: str, rate_hz: float) -> None:
        """Deliver ``name``'s frames at ``rate_hz`` (0: none); ValueError on an unknown camera."""


# ---------------------------------------------------------------- perception ports
# (what a detector in the drivers reports; ``pronghorn.perception.ports`` puts it in the world)


class MarkerSighting(NamedTuple):
    """A marker seen from the base: its target point [m] and unit axis (into the target), base frame."""

    point_B: np.ndarray
    axis_B: np.ndarray


class MarkerDetector(Protocol):
    """Finds named markers in the robot's view."""

    markers: tuple[str, ...]

    def detect(self, marker: str) -> MarkerSighting | None:
        """The marker as seen now, or None when it is not in view."""


class ThermalCamera(Protocol):
    """The thermal camera's hottest pixel."""

    def max_temperature(self) -> float:
        """The thermal image's maximum now [°C] (NaN when no image can be had)."""
