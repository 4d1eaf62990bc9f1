"""Simulated proprioceptive sensors with seeded noise and biases (docs/SCENARIOS.md defaults).

Nothing here gives the base position or the contact state: a state estimator has to
infer them from the IMU and the joint encoders, as on the real robot.
"""

from __future__ import annotations

import math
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
        noise: Noise model (defaults from docs/SCENARIOS.md).
        seed: Seed of the noise and of the bias signs; the same seed gives the same samples.
    """

    def __init__(self, sim: Simulator, noise: SensorNoise | None = None, seed: int = 0) -> None:
        self.sim = sim
        self.noise = noise or SensorNoise()
        self.rng = np.random.default_rng(seed)
        n = self.noise
        acc_bias = n.acc_bias * self.rng.choice([-1.0, 1.0], size=3)
        gyro_bias = n.gyro_bias * self.rng.choice([-1.0, 1.0], size=3)
        self._bias = np.concatenate([acc_bias, gyro_bias])  # accelerometer, gyroscope
        self._bias_walk = np.repeat([n.acc_bias_walk, n.gyro_bias_walk], 3)
        m = sim.model
        self._acc_adr = m.sensor_adr[m.sensor("imu_acc").id]
        self._gyro_adr = m.sensor_adr[m.sensor("imu_gyro").id]
        self._last_t: float | None = None
        self._scale: np.ndarray | None = None

    @property
    def acc_bias(self) -> np.ndarray:
        """The accelerometer's bias now [m/s²]."""
        return self._bias[0:3].copy()

    @property
    def gyro_bias(self) -> np.ndarray:
        """The gyroscope's bias now [rad/s]."""
        return self._bias[3:6].copy()

    def read(self) -> SensorReading:
        """Sample every sensor at the simulator's current time.

        One draw of all the noise per sample (the same stream as drawing it sensor by sensor: the
        bias walks, the IMU, then joint positions, velocities and torques; checked bitwise equal
        over 200 samples), and one vector for every reading: the clean values, plus the biases,
        plus the noise, in that order (the per-sensor form's values bit for bit, in 8 array
        operations instead of 20).
        """
        sim, n = self.sim, self.noise
        t = sim.time
        dt = 0.0 if self._last_t is None else max(t - self._last_t, 0.0)
        self._last_t = t
        d = sim.data
        q_j, qd_j = sim.joint_state()
        nj = len(q_j)
        if self._scale is None or len(self._scale) != 12 + 3 * nj:
            self._scale = np.concatenate(
                [
                    np.zeros(6),  # the bias walks (scaled by √dt below)
                    np.full(3, n.acc_noise),
                    np.full(3, n.gyro_noise),
                    np.full(nj, n.joint_pos_noise),
                    np.full(nj, n.joint_vel_noise),
                    np.full(nj, n.joint_torque_noise),
                ]
            )
        w = self.rng.standard_normal(12 + 3 * nj)
        self._bias = self._bias + (self._bias_walk * math.sqrt(dt)) * w[0:6]
        a, g = self._acc_adr, self._gyro_adr
        out = np.concatenate(
            (d.sensordata[a : a + 3], d.sensordata[g : g + 3], q_j, qd_j, sim.applied_torque())
        )
        out[0:6] += self._bias
        out += (w * self._scale)[6:]
        return SensorReading(
            t=t,
            acc=out[0:3],
            gyro=out[3:6],
            q_j=out[6 : 6 + nj],
            qd_j=out[6 + nj : 6 + 2 * nj],
            tau_j=out[6 + 2 * nj :],
        )
