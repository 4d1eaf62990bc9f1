"""NumPy reference implementation of the legged EKF (the oracle of the C++ filter).

``pronghorn.estimation.ekf.LeggedEkf`` is a thin wrapper over the C++ core's filter; this
module keeps the original dense NumPy implementation, written straight from the
specification in ``pronghorn.estimation.ekf``'s docstring, so tests can check the C++
filter against an independent implementation (same readings in, same states out).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pronghorn import _core
from pronghorn.control import core_model
from pronghorn.estimation.ekf import N_ERR, N_FEET, EkfParams, _vector

__all__ = ["ReferenceEkf"]

GRAVITY = np.array([0.0, 0.0, -9.81])
_P, _V, _PHI, _FEET, _BA, _BW = (
    slice(0, 3),
    slice(3, 6),
    slice(6, 9),
    slice(9, 21),
    slice(21, 24),
    slice(24, 27),
)


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _exp_so3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix exp([w]×) (Rodrigues)."""
    theta = float(np.linalg.norm(w))
    K = _skew(w)
    if theta < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(theta) / theta * K + (1.0 - np.cos(theta)) / theta**2 * K @ K


def _orthonormalize(R: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def _quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    x, y, z, w = quat / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 of a rotation matrix (Shepperd's method)."""
    tr = np.trace(R)
    if tr > max(R[0, 0], R[1, 1], R[2, 2]):
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s])
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


class ReferenceEkf:
    """NumPy Bloesch et al. (2013) EKF: the independent oracle of the C++ ``LeggedEkf``.

    Same API and maths as ``pronghorn.estimation.ekf.LeggedEkf`` (whose module docstring is
    the specification), written plainly with dense matrices; about 20x slower.

    Args:
        robot: Robot description (``feet`` in leg order, ``joint_names``).
        kin: The core's kinematics of the robot; built from ``core_model(robot)`` if omitted.
            The filter calls ``compute`` on it, so do not share it with code that expects
            its last computed state to survive.
        params: Noise model; defaults to ``EkfParams()``.

    Call ``reset`` with a known initial state before the first ``step``.
    """

    def __init__(self, robot, kin=None, params: EkfParams | None = None) -> None:
        self.robot = robot
        self.params = params or EkfParams()
        self.kin = kin if kin is not None else _core.Kinematics(core_model(robot))
        self._feet = [f.name for f in robot.feet]
        self._radii = np.array([f.radius for f in robot.feet])
        if len(self._feet) != N_FEET:
            raise ValueError(f"the EKF needs {N_FEET} feet, the robot has {len(self._feet)}")
        self._nj = len(robot.joint_names)
        offset = self.params.imu_offset if self.params.imu_offset is not None else robot.imu_offset
        self._r = np.asarray(offset, dtype=float)
        self._initialized = False
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        self._R = np.eye(3)
        self._feet_W = np.zeros((N_FEET, 3))
        self._ba = np.zeros(3)
        self._bw = np.zeros(3)
        self._P = np.eye(N_ERR)
        self._q_j = np.zeros(self._nj)
        self._qd_j = np.zeros(self._nj)
        self._omega = np.zeros(3)  # bias-corrected angular velocity of the last step (base frame)

    # ------------------------------------------------------------------ kinematics
    def _leg_kinematics(self, q_j: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        """Foot positions in the base frame and the rows of their Jacobians (one evaluation).

        Returns the positions (4 × 3) and the linear and angular Jacobian rows with respect
        to q_j (3 × nj each).
        """
        q = np.zeros(7 + self._nj)
        q[6] = 1.0
        q[7:] = q_j
        self.kin.compute(q, np.zeros(6 + self._nj))
        pos = np.empty((N_FEET, 3))
        lin, ang = [], []
        for i, name in enumerate(self._feet):
            pos[i] = np.asarray(self.kin.frame_pose(name)[0])
            J = np.asarray(self.kin.frame_jacobian(name))
            lin.append(J[0:3, 6:])
            ang.append(J[3:6, 6:])
        return pos, lin, ang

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
        if np.linalg.norm(q[3:7]) < 1e-9:
            raise ValueError("q has a zero quaternion")
        R = _quat_to_matrix(q[3:7])
        s, _, _ = self._leg_kinematics(q[7:])
        pp = self.params
        self._R = R
        self._omega = v[3:6].copy()
        self._p = q[0:3] + R @ self._r
        self._v = R @ (v[0:3] + np.cross(v[3:6], self._r))
        self._feet_W = q[0:3] + s @ R.T
        self._ba = np.zeros(3)
        self._bw = np.zeros(3)
        diag = np.concatenate(
            [
                np.full(3, pp.init_pos_std**2),
                np.full(3, pp.init_pos_std**2),
                np.full(3, pp.init_rot_std**2),
                np.full(12, pp.init_foot_std**2),
                np.full(3, pp.init_acc_bias_std**2),
                np.full(3, pp.init_gyro_bias_std**2),
            ]
        )
        self._P = np.diag(diag)
        self._q_j = q[7:].copy()
        self._qd_j = v[6:].copy()
        self._initialized = True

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
        if not self._initialized:
            raise ValueError("call reset() before step()")
        acc = _vector(getattr(reading, "acc", None), 3, "acc")
        gyro = _vector(getattr(reading, "gyro", None), 3, "gyro")
        q_j = _vector(getattr(reading, "q_j", None), self._nj, "q_j")
        qd_j = _vector(getattr(reading, "qd_j", None), self._nj, "qd_j")
        if isinstance(contacts, (str, bytes)) or len(contacts) != N_FEET:
            raise ValueError(f"contacts must have {N_FEET} flags, one per foot")
        stance = [bool(c) for c in contacts]
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise ValueError("dt must be a number") from None
        if not (np.isfinite(dt) and 0.0 < dt <= 1.0):
            raise ValueError(f"dt must be in (0, 1] s, got {dt}")

        s, jac_lin, jac_ang = self._leg_kinematics(q_j)
        p, v, R, feet, ba, bw, P = self._predict(acc, gyro, stance, dt)
        if self.params.rolling_feet:
            feet = feet + dt * self._rolling_velocity(jac_ang, qd_j, gyro - self._bw, stance)
        p, v, R, feet, ba, bw, P = self._update(s, jac_lin, stance, p, v, R, feet, ba, bw, P)
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(p)) and np.all(np.isfinite(R))):
            raise ValueError("the filter diverged on this input (non-finite state)")
        # commit
        self._p, self._v, self._R, self._feet_W, self._ba, self._bw, self._P = p, v, R, feet, ba, bw, P
        self._omega = gyro - bw
        self._q_j = q_j
        self._qd_j = qd_j

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Estimated (q, v) in Pinocchio conventions.

        Returns:
            ``q = [p_WB, quat_WB (x y z w), q_j]`` and ``v = [v_B, ω_B, q̇_j]`` with the base
            velocity in the base frame, ω the bias-corrected gyro and the joints taken from
            the last encoder reading.
        """
        q = np.concatenate([self.p_W, _matrix_to_quat(self._R), self._q_j])
        v = np.concatenate([self._R.T @ self.v_W, self._omega, self._qd_j])
        return q, v

    # ------------------------------------------------------------------ properties
    @property
    def p_W(self) -> np.ndarray:
        """Base origin position in the world [m]."""
        return self._p - self._R @ self._r

    @property
    def v_W(self) -> np.ndarray:
        """Base origin velocity in world axes [m/s]."""
        return self._v - self._R @ np.cross(self._omega, self._r)

    @property
    def R_WB(self) -> np.ndarray:
        """Base orientation (3 × 3)."""
        return self._R.copy()

    @property
    def feet_W(self) -> np.ndarray:
        """Estimated foot contact points in the world (4 × 3) [m]."""
        return self._feet_W.copy()

    @property
    def bias_acc(self) -> np.ndarray:
        """Accelerometer bias estimate [m/s²]."""
        return self._ba.copy()

    @property
    def bias_gyro(self) -> np.ndarray:
        """Gyroscope bias estimate [rad/s]."""
        return self._bw.copy()

    @property
    def covariance(self) -> np.ndarray:
        """Error-state covariance (27 × 27, IMU-point translation; see the module docstring)."""
        return self._P.copy()

    # ------------------------------------------------------------------ filter
    def _rolling_velocity(self, jac_ang, qd_j, omega_B, stance) -> np.ndarray:
        """Velocity of each stance foot's sphere centre when it rolls on flat ground (4 × 3).

        A sphere of radius r rolling without slipping has v_centre = ω × (r n): the centre
        of a foot pivoting under its leg moves by r Δθ per step. Feet out of contact: 0.
        """
        out = np.zeros((N_FEET, 3))
        up = np.array([0.0, 0.0, 1.0])
        for i in range(N_FEET):
            if not stance[i]:
                continue
            w_B = omega_B + jac_ang[i] @ qd_j
            out[i] = np.cross(self._R @ w_B, self._radii[i] * up)
        return out

    def _predict(self, acc, gyro, stance, dt):
        pp = self.params
        R = self._R
        f = acc - self._ba
        w = gyro - self._bw
        a_W = R @ f + GRAVITY
        p = self._p + dt * self._v + 0.5 * dt * dt * a_W
        v = self._v + dt * a_W
        R_new = _orthonormalize(R @ _exp_so3(dt * w))

        A = np.zeros((N_ERR, N_ERR))
        A[_P, _V] = np.eye(3)
        A[_V, _PHI] = -_skew(R @ f)
        A[_V, _BA] = -R
        A[_PHI, _BW] = -R
        Ad = A * dt
        Ad2 = Ad @ Ad
        Phi = np.eye(N_ERR) + Ad + 0.5 * Ad2 + Ad2 @ Ad / 6.0

        qc = np.zeros(N_ERR)
        qc[_V] = pp.acc_noise**2
        qc[_PHI] = pp.gyro_noise**2
        for i, c in enumerate(stance):
            sigma = pp.foot_noise_contact if c else pp.foot_noise_swing
            qc[9 + 3 * i : 12 + 3 * i] = sigma**2
        qc[_BA] = pp.acc_bias_walk**2
        qc[_BW] = pp.gyro_bias_walk**2
        # R Σ Rᵀ = Σ for the isotropic IMU noises, so Q_c is diagonal in world axes.
        Qc = np.diag(qc)
        Qd = 0.5 * (Phi @ Qc @ Phi.T + Qc) * dt
        P = Phi @ self._P @ Phi.T + Qd
        return p, v, R_new, self._feet_W.copy(), self._ba.copy(), self._bw.copy(), 0.5 * (P + P.T)

    def _update(self, s, jac, stance, p, v, R, feet, ba, bw, P):
        idx = [i for i, c in enumerate(stance) if c]
        if not idx:
            return p, v, R, feet, ba, bw, P
        pp = self.params
        m = 3 * len(idx)
        y = np.empty(m)
        H = np.zeros((m, N_ERR))
        Rn = np.zeros((m, m))
        Rt = R.T
        enc = pp.encoder_noise**2
        for k, i in enumerate(idx):
            rows = slice(3 * k, 3 * k + 3)
            d = feet[i] - p
            y[rows] = (s[i] - self._r) - Rt @ d
            H[rows, _P] = -Rt
            H[rows, _PHI] = Rt @ _skew(d)
            H[rows, 9 + 3 * i : 12 + 3 * i] = Rt
            Rn[rows, rows] = pp.kinematics_noise**2 * np.eye(3) + enc * jac[i] @ jac[i].T
        PHt = P @ H.T
        S = H @ PHt + Rn
        K = np.linalg.solve(S, PHt.T).T
        dx = K @ y
        IKH = np.eye(N_ERR) - K @ H
        P = IKH @ P @ IKH.T + K @ Rn @ K.T
        # inject the error; covariance reset for the global orientation error
        dphi = dx[_PHI]
        p = p + dx[_P]
        v = v + dx[_V]
        R = _orthonormalize(_exp_so3(dphi) @ R)
        feet = feet + dx[_FEET].reshape(N_FEET, 3)
        ba = ba + dx[_BA]
        bw = bw + dx[_BW]
        G = np.eye(N_ERR)
        G[_PHI, _PHI] = np.eye(3) + 0.5 * _skew(dphi)  # δφ⁺ ≈ (I + ½[dφ]×) δφ - dφ
        P = G @ P @ G.T
        return p, v, R, feet, ba, bw, 0.5 * (P + P.T)
