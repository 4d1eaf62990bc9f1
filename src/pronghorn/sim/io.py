"""``SimIO``: the simulated robot behind the hardware seam, in process (lockstep).

``read()`` samples the simulated sensors (``pronghorn.sim.sensors``) at the simulator's time;
``write()`` applies the joint command and advances the physics by one control period, so the
robot program and the physics take turns (lockstep on simulated time). Ground truth is on the
evaluation port, ``truth()`` and ``sim``, which scenarios and tests read for their metrics and the
robot program never does.
"""

from __future__ import annotations

import numpy as np

from pronghorn.model.description import RobotDescription
from pronghorn.model.mjcf import SimContactSettings
from pronghorn.robot_io import MOCAP_SIZE, CameraImage, JointCommand, SensorFrame
from pronghorn.sim.sensors import SensorNoise, SensorSuite
from pronghorn.sim.world import SceneBuilder, Simulator

__all__ = ["SimIO", "IDEAL_SENSORS", "substeps"]

# noiseless encoders and IMU: the controller scenarios with a motion-capture base state
IDEAL_SENSORS = SensorNoise(
    acc_noise=0.0,
    acc_bias=0.0,
    acc_bias_walk=0.0,
    gyro_noise=0.0,
    gyro_bias=0.0,
    gyro_bias_walk=0.0,
    joint_pos_noise=0.0,
    joint_vel_noise=0.0,
    joint_torque_noise=0.0,
)


def substeps(control_rate: float, max_timestep: float) -> int:
    """Physics steps per control period: the fewest that keep the step at most ``max_timestep``."""
    return max(1, int(np.ceil(1.0 / (control_rate * max_timestep) - 1e-9)))


class SimIO:
    """MuJoCo physics of one robot in one scene, seen through its sensors.

    Args:
        robot: Robot description.
        scene: World geometry builders.
        contact: Physics settings; its ``timestep`` is the physics step.
        control_rate: The robot program's rate [Hz]; one ``write`` advances 1/control_rate.

    Put the robot at its start with ``sim.set_state``, then ``start_sensors``.
    """

    def __init__(
        self,
        robot: RobotDescription,
        scene: list[SceneBuilder] | None,
        contact: SimContactSettings,
        control_rate: float,
    ) -> None:
        self.robot = robot
        self.sim = Simulator(robot, scene, contact)
        self.control_rate = float(control_rate)
        self.n_sub = max(1, int(round(1.0 / (control_rate * contact.timestep))))
        self.mocap = False
        self.lockstep = True  # the physics waits for each command (``robot_io.Lockstep``)
        self.clock = None  # the drivers' clock when set (wall time); default: the simulated time
        self.sensors: SensorSuite | None = None
        self.writes = 0
        self.last_command: JointCommand | None = None
        self.camera_params = None  # the thermal scene (``sim.cameras.CameraParams``); None: default
        self._cameras = None  # ``MountedCameras``, made at the first frame asked for
        self._camera_rate: dict[str, float] = {}
        self._camera_due: dict[str, float] = {}
        self.camera_error = ""  # why the last frame could not be rendered
        self.camera_frames = 0
        self.camera_render_s = 0.0  # total rendering time [s]

    def start_sensors(self, noise: SensorNoise | None = None, seed: int = 0, mocap: bool = False) -> None:
        """Start the sensors at the robot's state now.

        Args:
            noise: Sensor noise (default: ``SensorNoise()``; ``IDEAL_SENSORS``: noiseless).
            seed: Seed of the noise.
            mocap: Whether frames carry the true base pose and twist (a motion-capture system).
        """
        self.sensors = SensorSuite(self.sim, noise, seed=seed)
        self.mocap = mocap

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.sim.time

    # ---------------------------------------------------------------- the seam
    def read(self) -> SensorFrame:
        """The sensors sampled now."""
        if self.sensors is None:
            raise RuntimeError("SimIO.start_sensors() was not called")
        r = self.sensors.read()
        mocap = None
        if self.mocap:
            q, v = self.sim.state()
            mocap = np.empty(MOCAP_SIZE)
            mocap[0:7], mocap[7:13] = q[0:7], v[0:6]
        stamp = r.t if self.clock is None else self.clock()
        frame = SensorFrame(stamp, r.q_j, r.qd_j, r.tau_j, r.gyro, r.acc, mocap=mocap)
        if self._camera_rate:
            self._render_due(frame)
        return frame

    def set_camera_rate(self, name: str, rate_hz: float) -> None:
        """Render camera ``name``'s frames into the sensor frames at ``rate_hz`` (0: none)."""
        self.robot.camera(name)  # KeyError naming the robot's cameras
        if not (np.isfinite(rate_hz) and 0.0 <= rate_hz <= 30.0):
            raise ValueError(f"camera rate must be in [0, 30] Hz, got {rate_hz}")
        if rate_hz == 0.0:
            self._camera_rate.pop(name, None)
        elif name not in self._camera_rate:
            self._camera_rate[name] = float(rate_hz)
            self._camera_due[name] = self.sim.time  # the first frame now
        else:
            self._camera_rate[name] = float(rate_hz)

    def _render_due(self, frame: SensorFrame) -> None:
        t = self.sim.time
        for name, rate in self._camera_rate.items():
            if t + 1e-9 < self._camera_due[name]:
                continue
            self._camera_due[name] = max(self._camera_due[name] + 1.0 / rate, t)
            try:
                if self._cameras is None:
                    from pronghorn.sim.cameras import MountedCameras

                    self._cameras = MountedCameras(self.sim, self.robot.cameras, self.camera_params)
                pixels = self._cameras.render(name)
            except Exception as err:  # no OpenGL here: the frame is missing, with the reason
                self.camera_error = f"camera '{name}': {err}"
                continue
            self.camera_frames += 1
            self.camera_render_s += self._cameras.render_s
            frame.images[name] = CameraImage(frame.stamp, pixels)

    def write(self, command: JointCommand) -> None:
        """Apply the command and advance the physics by one control period."""
        sim = self.sim
        self.last_command = command
        if not command.has_pd:
            sim.apply(command.tau)
            sim.step(self.n_sub)
        else:  # the drives close their PD loop at the physics rate
            command.validate(len(self.robot.joint_names))
            for _ in range(self.n_sub):
                sim.apply(command.torque(*sim.joint_state()))
                sim.step(1)
        self.writes += 1

    def now(self) -> float:
        """The drivers' clock now (the simulated time, unless ``clock`` is set)."""
        return self.sim.time if self.clock is None else self.clock()

    # ---------------------------------------------------------------- evaluation port
    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        """The true state (q, v) in Pinocchio conventions: for metrics, never for the robot program."""
        return self.sim.state()
