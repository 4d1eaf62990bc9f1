"""Simulated proprioceptive sensors with seeded noise and biases (SCENARIOS.md defaults).

Nothing here gives the base position or the contact state: a state estimator has to
infer them from the IMU and the joint encoders, as on the real robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pronghorn.sim.world import Simulator

__all__ = ["SensorNoise", "SensorReading", "SensorSuite"]


@dataclass(frozen=True)
class SensorNoise:
    """1σ white noise per sample, constant biases and bias random walks (per √s)."""

    acc_noise: float = 0.05  # m/s²
    acc_bias: float = 0.05  # m/s², per axis, random sign
    acc_bias_walk: float = 0.001  # m/s² / √s
    gyro_noise: float = 0.005  # rad/s
    gyro_bias: float = 0.002  # rad/s
    gyro_bias_walk: float = 0.0001  # rad/s / √s
    joint_pos_noise: float = 0.0005  # rad
    joint_vel_noise: float = 0.05  # rad/s
    joint_torque_noise: float = 0.5  # N·m

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"sensor noise {name} must be finite and >= 0, got {value}")


@dataclass
class SensorReading:
    """One sample of every sensor (IMU in the IMU frame, which is aligned with the base)."""

    t: float
    acc: np.ndarray  # specific force [m/s²], (3,)
    gyro: np.ndarray  # angular velocity [rad/s], (3,)
    q_j: np.ndarray  # joint positions [rad], Pinocchio order
    qd_j: np.ndarray  # joint velocities [rad/s]
    tau_j: np.ndarray  # measured joint torques [N·m]
    extra: dict = field(default_factory=dict)


class SensorSuite:
    """IMU and joint sensors of a simulated robot.

    Args:
        sim: The simulator whose state is sampled.
        noise: Noise model (defaults from SCENARIOS.md).
        seed: Seed of the noise and of the bias signs; the same seed gives the same samples.
    """

    def __init__(self, sim: Simulator, noise: SensorNoise | None = None, seed: int = 0) -> None:
        self.sim = sim
        self.noise = noise or SensorNoise()
        self.rng = np.random.default_rng(seed)
        n = self.noise
        self.acc_bias = n.acc_bias * self.rng.choice([-1.0, 1.0], size=3)
        self.gyro_bias = n.gyro_bias * self.rng.choice([-1.0, 1.0], size=3)
        m = sim.model
        self._acc_adr = m.sensor_adr[m.sensor("imu_acc").id]
        self._gyro_adr = m.sensor_adr[m.sensor("imu_gyro").id]
        self._last_t: float | None = None

    def read(self) -> SensorReading:
        """Sample every sensor at the simulator's current time."""
        sim, n, rng = self.sim, self.noise, self.rng
        t = sim.time
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        self.acc_bias = self.acc_bias + n.acc_bias_walk * np.sqrt(dt) * rng.standard_normal(3)
        self.gyro_bias = self.gyro_bias + n.gyro_bias_walk * np.sqrt(dt) * rng.standard_normal(3)
        d = sim.data
        acc = (
            d.sensordata[self._acc_adr : self._acc_adr + 3]
            + self.acc_bias
            + n.acc_noise * rng.standard_normal(3)
        )
        gyro = (
            d.sensordata[self._gyro_adr : self._gyro_adr + 3]
            + self.gyro_bias
            + n.gyro_noise * rng.standard_normal(3)
        )
        q, v = sim.state()
        nj = len(q) - 7
        return SensorReading(
            t=t,
            acc=acc.copy(),
            gyro=gyro.copy(),
            q_j=q[7:] + n.joint_pos_noise * rng.standard_normal(nj),
            qd_j=v[6:] + n.joint_vel_noise * rng.standard_normal(nj),
            tau_j=sim.applied_torque() + n.joint_torque_noise * rng.standard_normal(nj),
        )
