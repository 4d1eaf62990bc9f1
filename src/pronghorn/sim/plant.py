"""``pronghorn plant``: the simulated robot as its own process, behind the hardware seam on Zenoh.

It publishes ``<prefix>/plant/frame`` (``comm.frames``: a ``SensorFrame`` with its sequence number)
and takes ``<prefix>/plant/command`` (a ``JointCommand`` answering a frame's sequence), in one of
two modes:

- **lockstep** (tests, deterministic): frame k goes out, the physics waits for the command that
  answers k, applies it for one control period, and frame k + 1 goes out. Simulated time advances
  only with the robot program's commands; frames carry it as their stamp.
- **free-running** (as a robot's drivers): every period on the wall clock (``realtime`` times
  faster when asked) the latest command is applied (none for ``drive_timeout_s``: zero torque, as
  a drive's own watchdog) and a frame stamped with the machine's monotonic clock goes out. Until
  the first command the physics is held (the robot stands where it was put).

The robot's cameras: ``plant/camera_rate`` (``{"camera", "rate_hz"}``) starts or stops a camera's
frames, rendered in the loop and published on ``plant/image`` just before the sensor frame they
belong to. The plant's side of perception answers queries: ``plant/markers`` (the site's registry:
each target's tag id, size and place on the tag),
``plant/detect`` (a marker's sighting from the base: 6 float64, or empty when out of view) and
``plant/thermal`` (the thermal image's maximum, float64). Its truth goes on ``truth/odom``
(``nav_msgs/Odometry``, 100 Hz of simulated time) and the world's geometry on ``scene``, for
viewers and scripted operators; the robot program never subscribes to either.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np

from pronghorn.comm.frames import decode_command, encode_frame, encode_image
from pronghorn.comm.messages import MessageError, _header, encode_odometry, typestore
from pronghorn.comm.session import declare_realtime_publisher, keys, open_session
from pronghorn.model.description import DEFAULT_ROBOT
from pronghorn.robot_io import JointCommand
from pronghorn.sim.io import SimIO
from pronghorn.sim.world import scene_geometry

__all__ = ["PlantServer"]


class PlantServer:
    """Serve ``io`` (a started ``SimIO``) under ``prefix`` until ``stop``."""

    def __init__(
        self,
        io: SimIO,
        perception,
        prefix: str = f"pronghorn/{DEFAULT_ROBOT}",
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        lockstep: bool = True,
        realtime: float = 1.0,
        drive_timeout_s: float = 0.05,
    ) -> None:
        if not (realtime > 0.0 and np.isfinite(realtime)):
            raise ValueError("realtime must be > 0")
        self.io, self.perception, self.lockstep, self.realtime = io, perception, lockstep, realtime
        self.drive_timeout_s = drive_timeout_s
        self.n_joints = len(io.robot.joint_names)
        self.k = keys(prefix)
        self._session = open_session(listen, connect)
        self._frame_pub = declare_realtime_publisher(self._session, self.k["plant/frame"])
        self._truth_pub = self._session.declare_publisher(self.k["truth/base"])
        self._cmd_sub = self._session.declare_subscriber(self.k["plant/command"], self._on_command)
        self._image_pub = self._session.declare_publisher(self.k["plant/image"])
        self._rate_sub = self._session.declare_subscriber(self.k["plant/camera_rate"], self._on_camera_rate)
        self._camera_rates: dict[str, float] = {}  # asked by the robot program, applied in the loop
        # the site's tag registry (name → [tag id, size, target in the tag frame]), for the robot
        registry = {n: [s.tag_id, s.size_m, list(s.target_T)] for n, s in (perception.registry or {}).items()}
        markers = json.dumps(registry).encode()
        self._queryables = [
            self._session.declare_queryable(self.k["plant/markers"], lambda q: q.reply(q.key_expr, markers)),
            self._session.declare_queryable(self.k["plant/detect"], self._on_detect),
            self._session.declare_queryable(self.k["plant/thermal"], self._on_thermal),
        ]
        scene = json.dumps(scene_geometry(io.sim)).encode()
        self._queryables.append(
            self._session.declare_queryable(self.k["scene"], lambda q: q.reply(q.key_expr, scene))
        )
        if io.clock is None and not lockstep:
            io.clock = time.monotonic  # free-running: frames stamped as a robot's drivers do
        # the first truth message builds the ROS type store (tens of ms): not inside the loop
        encode_odometry(typestore(), _header(typestore(), 0.0, "world"), *io.truth())
        self._cond = threading.Condition()
        self._command: tuple[int, JointCommand, float] | None = None  # seq, command, arrival
        self._stop = threading.Event()
        self.seq = 0
        self.rejected = 0
        self.last_reason = ""
        self.after_step = None  # called with the simulated time after each period (stage tracking)

    # ---------------------------------------------------------------- the network's threads
    def _on_camera_rate(self, sample) -> None:
        try:
            ask = json.loads(sample.payload.to_bytes())
            name, rate = str(ask["camera"]), float(ask["rate_hz"])
            self.io.robot.camera(name)
            if not (np.isfinite(rate) and 0.0 <= rate <= 30.0):
                raise ValueError(f"camera rate {rate} Hz is outside [0, 30]")
        except (ValueError, KeyError, TypeError) as err:
            self.rejected += 1
            self.last_reason = f"camera rate: {err}"
            return
        with self._cond:
            self._camera_rates[name] = rate

    def _on_command(self, sample) -> None:
        try:
            seq, cmd = decode_command(sample.payload.to_bytes(), self.n_joints)
        except MessageError as err:
            self.rejected += 1
            self.last_reason = str(err)
            return
        with self._cond:
            if self._command is None or seq >= self._command[0]:
                self._command = (seq, cmd, time.monotonic())
                self._cond.notify_all()

    def _on_detect(self, query) -> None:
        name = query.payload.to_bytes().decode() if query.payload is not None else ""
        detector = self.perception.markers
        try:
            seen = detector.detect(name) if detector is not None else None
        except ValueError:
            seen = None
        data = b"" if seen is None else np.concatenate([seen.point_B, seen.axis_B]).astype("<f8").tobytes()
        query.reply(query.key_expr, data)

    def _on_thermal(self, query) -> None:
        camera = self.perception.thermal
        value = camera.max_temperature() if camera is not None else float("nan")
        query.reply(query.key_expr, np.array([value], dtype="<f8").tobytes())

    # ---------------------------------------------------------------- the plant's loop
    def stop(self) -> None:
        """Make ``run`` return."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    def run(self, duration_s: float | None = None) -> None:
        """Step and publish until ``stop`` (or ``duration_s`` of simulated time)."""
        period = 1.0 / self.io.control_rate
        t_wall0 = time.perf_counter()
        while not self._stop.is_set() and (duration_s is None or self.io.time < duration_s):
            self.seq += 1
            with self._cond:
                rates, self._camera_rates = self._camera_rates, {}
            for name, rate in rates.items():
                self.io.set_camera_rate(name, rate)
            sample = self.io.read()
            for name, image in sample.images.items():  # before the frame: it arrives with it
                self._image_pub.put(encode_image(name, image))
            frame = encode_frame(self.seq, sample)
            self._frame_pub.put(frame)
            if self.lockstep:
                command = self._wait_for(self.seq, frame)
                if command is None:
                    break
            else:
                ahead = t_wall0 + self.seq * period / self.realtime - time.perf_counter()
                if ahead > 0:
                    time.sleep(ahead)
                command = self._latest()
                if command is None:  # held where it stands until a robot program first commands
                    continue
            self.io.write(command)
            if self.seq % max(1, int(round(self.io.control_rate / 100))) == 0:
                ts = typestore()
                self._truth_pub.put(encode_odometry(ts, _header(ts, self.io.time, "world"), *self.io.truth()))
            if self.after_step is not None:
                self.after_step(self.io.time)

    def _wait_for(self, seq: int, frame: bytes) -> JointCommand | None:
        """The command answering frame ``seq`` (lockstep); None when stopped.

        The frame goes out again every 0.1 s while waiting: a robot program that subscribed after
        it was published (or a lost sample) still gets it.
        """
        with self._cond:
            while not self._stop.is_set():
                if self._command is not None and self._command[0] >= seq:
                    return self._command[1]
                if not self._cond.wait(0.1):
                    self._frame_pub.put(frame)
        return None

    def _latest(self) -> JointCommand | None:
        """The newest command; zero torque when none arrived for ``drive_timeout_s``; None before any."""
        with self._cond:
            c = self._command
        if c is None:
            return None
        if time.monotonic() - c[2] > self.drive_timeout_s:
            return JointCommand(np.zeros(self.n_joints))
        return c[1]

    def close(self) -> None:
        """Leave the network."""
        self._session.close()
