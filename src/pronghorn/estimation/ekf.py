"""Error-state EKF fusing leg kinematics and an IMU (Bloesch et al., RSS 2013).

Reference: M. Bloesch, M. Hutter, M. Hoepflinger, S. Leutenegger, C. Gehring, C. D. Remy,
R. Siegwart, "State Estimation for Legged Robots - Consistent Fusion of Leg Kinematics and
IMU", Robotics: Science and Systems, 2013.

Conventions:

* The filter is formulated at the IMU, as in the paper: the translational states ``p`` and
  ``v`` are the position and world-frame velocity of the IMU point. The IMU frame is
  aligned with the base frame and sits at ``RobotDescription.imu_offset`` in it, so the base
  origin is ``p - R r`` and its velocity ``v - R (ω × r)``. The public properties
  ``p_W`` / ``v_W`` and ``state()`` return the *base origin*; ``covariance`` is that of the
  internal (IMU-point) error state.
* Orientation error is *global* (world frame): ``R = exp([δφ]×) R̂``. With this choice the
  yaw error is the world-z component of ``δφ``, the unobservable direction of the paper.
* Error state (27): ``δp (0:3), δv (3:6), δφ (6:9), δp_1..4 (9:21), δb_a (21:24),
  δb_w (24:27)``; true = estimate + error for every vector state.

Linearisation (continuous time, ``f̂ = acc - b̂_a``, ``ω̂ = gyro - b̂_w``)::

    δṗ   = δv
    δv̇   = -[R̂ f̂]× δφ - R̂ δb_a - R̂ n_a
    δφ̇   = -R̂ δb_w - R̂ n_w
    δṗ_i = n_p,i                     (large for feet not in contact; the estimate of a
                                      stance foot centre moves with its rolling velocity
                                      ω × r n, a known input, when ``rolling_feet``)
    δḃ_a = n_ba,  δḃ_w = n_bw

discretised as ``Φ = exp(A dt)`` (truncated after the cubic term, which is exact in the
nilpotent chain p ← v ← φ ← b_w) and ``Q_d = ½ (Φ Q_c Φᵀ + Q_c) dt``. The kinematic
measurement of stance foot i is the foot position relative to the IMU in IMU axes,
``s_i = FK_i(q_j) - r``, predicted by ``h_i = R̂ᵀ (p̂_i - p̂)`` with Jacobian
``∂h/∂δp = -R̂ᵀ``, ``∂h/∂δφ = R̂ᵀ [p̂_i - p̂]×``, ``∂h/∂δp_i = R̂ᵀ``, and noise
``σ_kin² I + J_i Σ_enc J_iᵀ``.

Implementation: ``LeggedEkf`` is a thin wrapper over the C++ core's ``_core.LeggedEkf``
(``cpp/src/ekf.cpp``: fixed-size Eigen, no heap allocation per step, about 20x faster);
``pronghorn.estimation.ekf_reference.ReferenceEkf`` is the plain NumPy implementation of
the same maths, kept as the independent oracle of the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from pronghorn import _core
from pronghorn.control import core_model

__all__ = ["EkfParams", "LeggedEkf"]

N_FEET = 4
N_ERR = 27


@dataclass(frozen=True)
class EkfParams:
    """Noise model of the filter.

    Continuous-time densities: a white noise of standard deviation σ per sample at rate
    ``f`` has the density ``σ / √f``. The defaults match ``pronghorn.sim.sensors.SensorNoise``
    sampled at 400 Hz (0.05 m/s² → 0.0025 m/s²/√Hz; 0.005 rad/s → 2.5e-4 rad/s/√Hz).

    Attributes:
        acc_noise: Accelerometer white-noise density [m/s²/√Hz].
        gyro_noise: Gyroscope white-noise density [rad/s/√Hz].
        acc_bias_walk: Accelerometer bias random walk [m/s²/√s].
        gyro_bias_walk: Gyroscope bias random walk [rad/s/√s].
        foot_noise_contact: Foot position random walk while in contact (slip, rolling) [m/√s].
        foot_noise_swing: Foot position random walk while not in contact [m/√s].
        kinematics_noise: Standard deviation of the leg-kinematics model error [m].
        encoder_noise: Standard deviation of a joint encoder reading [rad].
        init_pos_std: Initial standard deviation of base position and velocity after ``reset``
            [m, m/s].
        init_rot_std: Initial standard deviation of the orientation after ``reset`` [rad].
        init_foot_std: Initial standard deviation of the foot positions (relative to FK) [m].
        init_acc_bias_std: Initial standard deviation of the accelerometer bias [m/s²].
        init_gyro_bias_std: Initial standard deviation of the gyroscope bias [rad/s].
        rolling_feet: Propagate stance foot centres as spheres rolling on flat ground
            (v = ω_shank × r n) instead of holding them fixed.
        imu_offset: IMU position in the base frame [m]; ``None`` takes the robot description's
            (which the simulator's ``imu`` site also uses).
    """

    acc_noise: float = 0.0025
    gyro_noise: float = 2.5e-4
    acc_bias_walk: float = 0.001
    gyro_bias_walk: float = 1e-4
    foot_noise_contact: float = 0.002
    foot_noise_swing: float = 10.0
    kinematics_noise: float = 0.001
    encoder_noise: float = 0.0005
    init_pos_std: float = 0.001
    init_rot_std: float = 0.001
    init_foot_std: float = 0.001
    init_acc_bias_std: float = 0.1
    init_gyro_bias_std: float = 0.005
    imu_offset: tuple[float, float, float] | None = None
    rolling_feet: bool = True

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if value is None or isinstance(value, bool):
                continue
            values = np.atleast_1d(np.asarray(value, dtype=float))
            if not np.all(np.isfinite(values)):
                raise ValueError(f"EKF parameter {name} must be finite, got {value}")
            if name == "imu_offset":
                if values.shape != (3,):
                    raise ValueError(f"EKF parameter imu_offset must have 3 values, got {value}")
            elif values[0] <= 0.0:
                raise ValueError(f"EKF parameter {name} must be > 0, got {value}")


def _vector(value, n: int, what: str) -> np.ndarray:
    """``value`` as a finite float vector of length n, or ValueError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be {n} numbers") from None
    if arr.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} contains NaN or Inf")
    return arr.copy()


class LeggedEkf:
    """Bloesch et al. (2013) EKF: IMU prediction, stance-leg kinematics update (C++ core).

    Args:
        robot: Robot description (``feet`` in leg order, ``joint_names``).
        kin: The core's kinematics of the robot (a ``_core.Kinematics``, or its
            ``_core.RobotModel``); only its model is used, the filter evaluates the leg
            kinematics in its own workspace. Built from ``core_model(robot)`` if omitted.
        params: Noise model; defaults to ``EkfParams()``.

    Call ``reset`` with a known initial state before the first ``step``.
    """

    def __init__(self, robot, kin=None, params: EkfParams | None = None) -> None:
        self.robot = robot
        self.params = params or EkfParams()
        feet = list(robot.feet)
        if len(feet) != N_FEET:
            raise ValueError(f"the EKF needs {N_FEET} feet, the robot has {len(feet)}")
        if kin is None:
            model = core_model(robot)
        elif isinstance(kin, _core.RobotModel):
            model = kin
        else:
            model = kin.model
        self._nj = len(robot.joint_names)
        if model.nj != self._nj:
            raise ValueError(f"the model has {model.nj} joints, the robot description {self._nj}")
        cp = _core.EkfParams()
        for f in fields(self.params):
            if f.name != "imu_offset":
                setattr(cp, f.name, getattr(self.params, f.name))
        offset = self.params.imu_offset if self.params.imu_offset is not None else robot.imu_offset
        cp.imu_offset = np.asarray(offset, dtype=float)
        self._f = _core.LeggedEkf(model, [f.name for f in feet], [float(f.radius) for f in feet], cp)
        self._step = self._f.step  # bound once: step() is on the control tick

    # ------------------------------------------------------------------ API
    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """Initialise from a known state (Pinocchio conventions); feet are placed by FK.

        Args:
            q: ``[p_WB, quat_WB (x y z w), q_j]``.
            v: ``[v_B (base frame), ω_B, q̇_j]``.

        Raises:
            ValueError: If q or v has the wrong size or is not finite (the filter is unchanged).
        """
        q = _vector(q, 7 + self._nj, "q")
        v = _vector(v, 6 + self._nj, "v")
        self._f.reset(q, v)

    def step(self, reading, contacts: Sequence[bool], dt: float) -> None:
        """One prediction with the IMU sample, then one update with the stance legs.

        Args:
            reading: A ``SensorReading`` (``acc``, ``gyro``, ``q_j``, ``qd_j``).
            contacts: Contact flag of each foot, in ``robot.feet`` order.
            dt: Time since the previous step [s].

        Raises:
            ValueError: On NaN/Inf or wrongly sized inputs, a non-positive dt, or before
                ``reset``; the filter state is left unchanged.
        """
        try:  # fast path: float arrays go to the core as they are; it checks sizes and values
            self._step(reading.acc, reading.gyro, reading.q_j, reading.qd_j, contacts, dt)
        except (TypeError, AttributeError):
            self._step_converted(reading, contacts, dt)

    def _step_converted(self, reading, contacts, dt) -> None:
        """``step`` for inputs the binding does not take as they are (lists, None, strings)."""
        if not self._f.initialized:
            raise ValueError("call reset() before step()")
        acc = _vector(getattr(reading, "acc", None), 3, "acc")
        gyro = _vector(getattr(reading, "gyro", None), 3, "gyro")
        q_j = _vector(getattr(reading, "q_j", None), self._nj, "q_j")
        qd_j = _vector(getattr(reading, "qd_j", None), self._nj, "qd_j")
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ValueError("dt must be a number") from None
        self._step(acc, gyro, q_j, qd_j, contacts, dt)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Estimated (q, v) in Pinocchio conventions.

        Returns:
            ``q = [p_WB, quat_WB (x y z w), q_j]`` and ``v = [v_B, ω_B, q̇_j]`` with the base
            velocity in the base frame, ω the bias-corrected gyro and the joints taken from
            the last encoder reading.
        """
        return self._f.state()

    # ------------------------------------------------------------------ properties
    @property
    def p_W(self) -> np.ndarray:
        """Base origin position in the world [m]."""
        return self._f.p_W

    @property
    def v_W(self) -> np.ndarray:
        """Base origin velocity in world axes [m/s]."""
        return self._f.v_W

    @property
    def R_WB(self) -> np.ndarray:
        """Base orientation (3 × 3)."""
        return self._f.R_WB

    @property
    def feet_W(self) -> np.ndarray:
        """Estimated foot contact points in the world (4 × 3) [m]."""
        return self._f.feet_W

    @property
    def bias_acc(self) -> np.ndarray:
        """Accelerometer bias estimate [m/s²]."""
        return self._f.bias_acc

    @property
    def bias_gyro(self) -> np.ndarray:
        """Gyroscope bias estimate [rad/s]."""
        return self._f.bias_gyro

    @property
    def covariance(self) -> np.ndarray:
        """Error-state covariance (27 × 27, IMU-point translation; see the module docstring)."""
        return self._f.covariance
