"""Rotations and trajectory blends shared by the robot program and the scenarios (NumPy only).

Quaternions are (x, y, z, w), as in Pinocchio. ``quat_xyzw`` follows MuJoCo's ``mju_mat2Quat``
(the largest component first, then normalised), checked against it in ``tests/test_geometry.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "TerrainPlane",
    "min_jerk",
    "quat_xyzw",
    "quat_matrix",
    "rot_log",
    "rot_logs",
    "rot_exp",
    "wxyz_matrices",
]


def min_jerk(t: float, t0: float, t1: float) -> tuple[float, float, float]:
    """Min-jerk blend s(t) ∈ [0, 1] with its first two derivatives."""
    if t <= t0:
        return 0.0, 0.0, 0.0
    if t >= t1:
        return 1.0, 0.0, 0.0
    T = t1 - t0
    x = (t - t0) / T
    s = 10 * x**3 - 15 * x**4 + 6 * x**5
    ds = (30 * x**2 - 60 * x**3 + 30 * x**4) / T
    dds = (60 * x - 180 * x**2 + 120 * x**3) / T**2
    return s, ds, dds


def _wxyz(R) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix: the largest component first."""
    m = np.asarray(R, dtype=float).reshape(9).tolist()
    if m[0] + m[4] + m[8] > 0:
        w = 0.5 * math.sqrt(1 + m[0] + m[4] + m[8])
        x, y, z = 0.25 * (m[7] - m[5]) / w, 0.25 * (m[2] - m[6]) / w, 0.25 * (m[3] - m[1]) / w
    elif m[0] > m[4] and m[0] > m[8]:
        x = 0.5 * math.sqrt(1 + m[0] - m[4] - m[8])
        w, y, z = 0.25 * (m[7] - m[5]) / x, 0.25 * (m[1] + m[3]) / x, 0.25 * (m[2] + m[6]) / x
    elif m[4] > m[8]:
        y = 0.5 * math.sqrt(1 - m[0] + m[4] - m[8])
        w, x, z = 0.25 * (m[2] - m[6]) / y, 0.25 * (m[1] + m[3]) / y, 0.25 * (m[5] + m[7]) / y
    else:
        z = 0.5 * math.sqrt(1 - m[0] - m[4] + m[8])
        w, x, y = 0.25 * (m[3] - m[1]) / z, 0.25 * (m[2] + m[6]) / z, 0.25 * (m[5] + m[7]) / z
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-15:
        return 1.0, 0.0, 0.0, 0.0
    if abs(n - 1.0) < 1e-15:  # as MuJoCo: already unit
        return w, x, y, z
    return w / n, x / n, y / n, z / n


def quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    w, x, y, z = _wxyz(R)
    return np.array([x, y, z, w])


def quat_matrix(quat) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(quat, dtype=float).tolist()
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def wxyz_matrices(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (N × 3 × 3) of unit quaternions in MuJoCo's order (N × 4, w x y z).

    ``mju_quat2Mat``'s formula, on a stack (a recorded series of ``qpos[3:7]``).
    """
    q = np.asarray(quat, dtype=float).reshape(-1, 4)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    R = np.empty((len(q), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = ww + xx - yy - zz, 2 * (xy - wz), 2 * (xz + wy)
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = 2 * (xy + wz), ww - xx + yy - zz, 2 * (yz - wx)
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = 2 * (xz - wy), 2 * (yz + wx), ww - xx - yy + zz
    return R


def rot_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R."""
    wxyz = np.array(_wxyz(R))
    if wxyz[0] < 0:
        wxyz = -wxyz
    s = np.linalg.norm(wxyz[1:])
    if s < 1e-12:
        return 2.0 * wxyz[1:]
    angle = 2.0 * np.arctan2(s, wxyz[0])
    return angle * wxyz[1:] / s


def rot_logs(R: np.ndarray) -> np.ndarray:
    """``rot_log`` of a stack of rotations (N × 3 × 3 → N × 3), for series recorded over a run.

    The quaternion of each (its trace branch; the others, for rotations past 120°, go through
    ``rot_log`` row by row), then 2 atan2(‖v‖, w) v / ‖v‖, as ``rot_log``.
    """
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    out = np.empty((len(R), 3))
    trace = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    ok = trace > 0
    Rk = R[ok]
    w = 0.5 * np.sqrt(1.0 + trace[ok])
    v = np.stack([Rk[:, 2, 1] - Rk[:, 1, 2], Rk[:, 0, 2] - Rk[:, 2, 0], Rk[:, 1, 0] - Rk[:, 0, 1]], axis=1)
    v *= (0.25 / w)[:, None]
    s = np.linalg.norm(v, axis=1)
    small = s < 1e-12
    scale = np.where(small, 2.0, 2.0 * np.arctan2(s, w) / np.where(small, 1.0, s))
    out[ok] = scale[:, None] * v
    for i in np.flatnonzero(~ok):
        out[i] = rot_log(R[i])
    return out


def rot_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector."""
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = np.asarray(w) / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


@dataclass(frozen=True)
class TerrainPlane:
    """The plane nᵀx = d (n unit, pointing up)."""

    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    offset: float = 0.0

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)):
            raise ValueError(f"terrain normal must be 3 finite values, got {self.normal!r}")
        if not (np.isfinite(self.offset) and np.linalg.norm(n) > 0.5 and n[2] > 0.1):
            raise ValueError("terrain normal must be finite, unit-ish and pointing up")
        # z = a − b x − c y, kept as floats: height() runs every control tick
        object.__setattr__(self, "_hz", (self.offset / n[2], n[0] / n[2], n[1] / n[2]))

    @staticmethod
    def from_slope(angle_rad: float, height: float = 0.0, heading_rad: float = 0.0) -> TerrainPlane:
        """A plane rising with ``angle_rad`` along ``heading_rad``, through (0, 0, height)."""
        n = np.array(
            [
                -np.sin(angle_rad) * np.cos(heading_rad),
                -np.sin(angle_rad) * np.sin(heading_rad),
                np.cos(angle_rad),
            ]
        )
        return TerrainPlane(tuple(n), float(n[2] * height))

    def height(self, x: float, y: float) -> float:
        """Z of the plane above (x, y)."""
        a, b, c = self._hz
        return float(a - b * x - c * y)
