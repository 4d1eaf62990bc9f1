"""From a haptic device to a foot target, and from the eq. 12 estimate back to the device.

``HapticMapping.update`` turns device samples into a shank target, never following a sample
blindly. In order, each sample is:

1. validated: a NaN/Inf position or a non-unit quaternion is rejected (the target holds);
2. checked for jumps: a sample more than ``max_jump_m`` from the previous one is rejected and
   the mapping waits for a new engagement (a glitching driver is not followed);
3. mapped: target = anchor + R_WB · scale · (device − device anchor), with the anchors set at
   each engagement (the clutch: button 0 held = engaged), orientation likewise;
4. bounded to the workspace (after Xin et al., ICRA 2020, "Bounded haptic teleoperation of a
   quadruped robot's foot posture"): the reachable region — a shell around the hip between
   ``reach_min_m`` and ``reach_max_m`` and a box in the base frame around the hip — and the
   force-feasible region: at most ``max_offset_m`` from the measured foot, which bounds the
   impedance force the target can command against an obstacle (K · offset);
5. rate limited to ``max_speed_mps`` and ``max_rate_rps``.

The reasons of every clamp or rejection come back with the target.

``HapticMapping.feedback`` maps the eq. 12 force estimate to the device: into the device frame,
low-pass filtered, scaled, and saturated at the device's limit (never above it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pronghorn.geometry import quat_matrix, rot_exp, rot_log
from pronghorn.haptics.device import DeviceState

__all__ = ["MappingParams", "MappingResult", "HapticMapping", "filter_gain"]


def filter_gain(hz: float, dt: float) -> float:
    """The gain of the feedback's first-order low-pass at ``hz`` for one step of ``dt`` [s]."""
    return 1.0 - math.exp(-2.0 * math.pi * hz * max(dt, 0.0))


@dataclass
class MappingParams:
    """Teleoperation mapping (runtime-changeable; validated by ``HapticMapping``)."""

    scale: float = 1.0  # foot displacement per device displacement
    rot_scale: float = 1.0  # foot rotation per device rotation
    max_speed_mps: float = 0.25  # fastest target motion [m/s]
    max_rate_rps: float = 1.0  # fastest target rotation [rad/s]
    max_jump_m: float = 0.03  # a sample this far from the previous one is rejected [m]
    reach_min_m: float = 0.20  # target distance from the hip [m]
    reach_max_m: float = 0.62  # the reference robot's stretched leg: 0.623 m from hip to sphere centre
    reach_band_m: float = 0.03  # outward motion slows down over this band inside reach_max_m [m]
    box_lo_m: tuple[float, float, float] = (-0.25, -0.25, -0.60)  # target − hip, base frame [m]
    box_hi_m: tuple[float, float, float] = (0.45, 0.25, 0.30)
    max_offset_m: float = 0.06  # farthest target from the measured foot [m] (the force bound)
    max_rotation_rad: float = 0.6  # farthest target rotation from its engagement pose [rad]
    force_scale: float = 0.2  # device force per estimated foot force
    force_filter_hz: float = 15.0
    force_limit_n: float | None = None  # default: the device's max_force_n
    # the force-limited press (``TeleopLink``): in contact (the estimate over contact_on_n), the
    # target's depth into the surface (along the estimated force) follows an admittance on the
    # force error, d(depth)/dt = admittance · (contact_force_max_n − |F̂|), never deeper than the
    # operator's: the push settles at contact_force_max_n (a button needs 16 N)
    contact_force_max_n: float = 30.0
    contact_on_n: float = 5.0
    admittance_mps_per_n: float = 0.01
    # the press's fastest motion into the surface in contact [m/s]: measured on estop (seeds 0-1,
    # 0.30/0.40/0.50 m, the button's cap rigid) peak foot force 31.6-34.2 N at 0.01 and 30.8-34.2 N
    # at 0.02; the operator-driven course's operator pushes on at 2 cm/s (with the cap soft: 104 N
    # unlimited, 42.8 N at 0.01, 38.8 N at 0.005)
    contact_speed_mps: float = 0.02

    def validate(self) -> None:
        """Raise ValueError with the first bad value."""
        for name in (
            "scale",
            "rot_scale",
            "max_speed_mps",
            "max_rate_rps",
            "max_jump_m",
            "max_offset_m",
            "reach_band_m",
        ):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (0.0 <= self.reach_min_m < self.reach_max_m):
            raise ValueError("reach limits need 0 <= reach_min_m < reach_max_m")
        if not np.all(np.asarray(self.box_lo_m) < np.asarray(self.box_hi_m)):
            raise ValueError("box_lo_m must be below box_hi_m on every axis")
        if not (0.0 < self.max_rotation_rad <= math.pi):
            raise ValueError("max_rotation_rad must be in (0, pi]")
        if not (0.0 <= self.force_scale and np.isfinite(self.force_scale)):
            raise ValueError("force_scale must be >= 0")
        if not (0.0 < self.force_filter_hz):
            raise ValueError("force_filter_hz must be > 0")
        if self.force_limit_n is not None and not (self.force_limit_n > 0.0):
            raise ValueError("force_limit_n must be > 0")
        for name in ("contact_force_max_n", "contact_on_n", "admittance_mps_per_n", "contact_speed_mps"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not self.contact_on_n < self.contact_force_max_n:
            raise ValueError("contact_on_n must be below contact_force_max_n")


@dataclass(frozen=True)
class MappingResult:
    """The target of one update and why it differs from the device's command, if it does."""

    position: np.ndarray  # shank target (world) [m]
    rotation: np.ndarray  # shank target (world) 3 × 3
    engaged: bool
    reasons: tuple[str, ...] = ()


class HapticMapping:
    """Device samples → a bounded, rate-limited shank target; eq. 12 estimate → device force.

    Args:
        params: Mapping parameters.
        position: The shank's pose when teleoperation starts (world).
        rotation: Its orientation (3 × 3).
        device_limit_n: The device's force limit (``HapticDevice.max_force_n``).
    """

    def __init__(
        self, params: MappingParams, position: np.ndarray, rotation: np.ndarray, device_limit_n: float
    ) -> None:
        params.validate()
        if not (np.isfinite(device_limit_n) and device_limit_n > 0.0):
            raise ValueError("device_limit_n must be > 0")
        self.params = params
        self.target_p = np.asarray(position, dtype=float).copy()
        self.target_R = np.asarray(rotation, dtype=float).copy()
        limit = params.force_limit_n if params.force_limit_n is not None else device_limit_n
        self.force_limit = float(min(limit, device_limit_n))  # never above what the device can render
        self._engaged = False
        self._wait_reengage = False
        self._last_dev: np.ndarray | None = None
        self._anchor_dev = np.zeros(3)
        self._anchor_dev_R = np.eye(3)
        self._anchor_p = self.target_p.copy()
        self._anchor_R = self.target_R.copy()
        self._force = np.zeros(3)
        self._t = None
        self.saturated = False  # the last force sent was cut to the device's limit
        self.saturated_ticks = 0

    def update(
        self,
        state: DeviceState | None,
        t: float,
        foot_W: np.ndarray,
        hip_W: np.ndarray,
        R_WB: np.ndarray,
    ) -> MappingResult:
        """Advance to time t with an optional new device sample.

        Args:
            state: The device's latest sample (``None``: none arrived; the target holds).
            t: Robot time [s] (for the rate limits).
            foot_W: Measured (estimated) shank position (world).
            hip_W: The leg's hip (``RobotDescription.hip_frame``) position (world): the reach's centre.
            R_WB: Base orientation: device axes are base axes.
        """
        p = self.params
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        reasons: list[str] = []
        desired_p, desired_R = self.target_p, self.target_R
        if state is not None:
            ok, why = _valid(state)
            if not ok:
                reasons.append(why)
            elif (
                self._last_dev is not None and np.linalg.norm(state.position - self._last_dev) > p.max_jump_m
            ):
                reasons.append(
                    f"jump of {np.linalg.norm(state.position - self._last_dev):.3f} m rejected: re-engage"
                )
                self._wait_reengage = True
                self._engaged = False
                self._last_dev = state.position.copy()
            else:
                self._last_dev = state.position.copy()
                engaged = state.engaged
                if not engaged:
                    self._wait_reengage = False  # releasing the button clears a rejected jump
                if engaged and not self._engaged and not self._wait_reengage:  # clutch: re-anchor
                    self._anchor_dev = state.position.copy()
                    self._anchor_dev_R = quat_matrix(state.quat_xyzw)
                    self._anchor_p, self._anchor_R = self.target_p.copy(), self.target_R.copy()
                self._engaged = engaged and not self._wait_reengage
                if self._engaged:
                    d_dev = R_WB @ (p.scale * (state.position - self._anchor_dev))
                    desired_p = self._anchor_p + d_dev
                    rel = quat_matrix(state.quat_xyzw) @ self._anchor_dev_R.T  # device rotation since engaged
                    rel = rot_exp(p.rot_scale * rot_log(R_WB @ rel @ R_WB.T))
                    desired_R = rel @ self._anchor_R
        desired_p, why = self._bound_position(desired_p, foot_W, hip_W, R_WB)
        reasons += why
        desired_R, why = self._bound_rotation(desired_R)
        reasons += why
        # rate limits; outward motion slows to zero at the reach limit, so a foot driven to
        # the stretched leg settles there instead of overshooting into it
        step = desired_p - self.target_p
        reach = p.max_speed_mps * dt
        if np.linalg.norm(step) > reach:
            step *= reach / np.linalg.norm(step)
            reasons.append("rate limit")
        rel = self.target_p - hip_W
        r = float(np.linalg.norm(rel))
        if r > 1e-9:
            u = rel / r
            out = float(step @ u)
            room = max(p.reach_max_m - r, 0.0)
            allowed = reach * min(room / p.reach_band_m, 1.0)
            if out > allowed:
                step -= (out - allowed) * u
                reasons.append("slowing at the reach limit")
        self.target_p = self.target_p + step
        w = rot_log(desired_R @ self.target_R.T)
        turn = p.max_rate_rps * dt
        if np.linalg.norm(w) > turn:
            w *= turn / np.linalg.norm(w)
            reasons.append("rotation rate limit")
        self.target_R = rot_exp(w) @ self.target_R
        return MappingResult(self.target_p.copy(), self.target_R.copy(), self._engaged, tuple(reasons))

    def _bound_position(self, x, foot_W, hip_W, R_WB):
        p, why = self.params, []
        rel = R_WB.T @ (x - hip_W)  # base frame, from the hip
        boxed = np.clip(rel, p.box_lo_m, p.box_hi_m)
        if np.any(boxed != rel):
            why.append("outside the workspace box")
        r = np.linalg.norm(boxed)
        if r > p.reach_max_m or r < p.reach_min_m:
            boxed = boxed * (min(max(r, p.reach_min_m), p.reach_max_m) / max(r, 1e-9))
            why.append("beyond the leg's reach")
        x = hip_W + R_WB @ boxed
        off = x - foot_W
        if np.linalg.norm(off) > p.max_offset_m:  # the force-feasible bound
            x = foot_W + off * (p.max_offset_m / np.linalg.norm(off))
            why.append("force bound: target too far from the foot")
        return x, why

    def _bound_rotation(self, R):
        w = rot_log(R @ self._anchor_R.T)
        if np.linalg.norm(w) > self.params.max_rotation_rad:
            w = w * (self.params.max_rotation_rad / np.linalg.norm(w))
            return rot_exp(w) @ self._anchor_R, ["rotation beyond the workspace"]
        return R, []

    def feedback(self, force_W: np.ndarray, R_WB: np.ndarray, dt: float) -> np.ndarray:
        """The force to render: f_dev = sat(scale · lowpass(R_WBᵀ F̂)) with |f_dev| ≤ the limit.

        The device is pushed the way the foot is pushed (F̂ is the force the environment
        exerts on the foot). A non-finite estimate renders nothing.
        """
        f = np.asarray(force_W, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)):
            self._force = np.zeros(3)
            self.saturated = False
            return np.zeros(3)
        alpha = filter_gain(self.params.force_filter_hz, dt)
        self._force = self._force + alpha * (R_WB.T @ f - self._force)
        out = self.params.force_scale * self._force
        n = float(np.linalg.norm(out))
        self.saturated = n > self.force_limit
        if self.saturated:  # (1 − 1e-12): the rounding of the scaling may not cross the limit
            self.saturated_ticks += 1
            out = out * (self.force_limit / n * (1.0 - 1e-12))
        return out


def _valid(state: DeviceState) -> tuple[bool, str]:
    pos, quat = np.asarray(state.position, dtype=float), np.asarray(state.quat_xyzw, dtype=float)
    if pos.shape != (3,) or quat.shape != (4,):
        return False, "device sample has the wrong shape (position 3, quaternion 4)"
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat)) and math.isfinite(state.t)):
        return False, "device sample contains NaN or Inf: rejected"
    if abs(np.linalg.norm(quat) - 1.0) > 1e-3:
        return False, "device quaternion is not unit norm: rejected"
    return True, ""
