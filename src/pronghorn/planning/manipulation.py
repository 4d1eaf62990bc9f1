"""Manipulation mode: stand on three legs and use the fourth foot as a manipulator.

Phases (paper §III-B, §IV-C): ``stand`` → ``shift`` (the base moves the CoM over the support
triangle of the three stance legs) → ``unload`` (the foot's normal-force bound ramps to 0) →
``lift`` (the foot leaves the contact set; its shank task, 6D or any subset of axes, lifts it)
→ ``manipulate`` (the shank follows ``set_target``: a haptic mapping, a mission's target) →
``place`` (back above its foothold, then down until the ground is felt) → ``load`` (the
normal-force bound ramps back up) → ``unshift`` → ``stand``.

Every transition is continuous in the controller's inputs: the base moves on min-jerk
profiles, a foot leaves or joins the contact set only at zero normal force, and its task
starts at its measured pose with zero velocity, so the torques change by a bounded amount per
tick (measured in ``tests/planning/test_manipulation.py``). ``start`` refuses, with a reason,
a request that would make the stance unstable or is out of order; ``stop`` may be called at
any time and returns to a stand from wherever the mode is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pronghorn import _core
from pronghorn.geometry import min_jerk, quat_matrix, quat_xyzw

__all__ = ["ManipulationMode", "ManipulationParams", "ManipulationRefused", "height_refusal"]


class ManipulationRefused(ValueError):
    """A manipulation request that cannot be carried out now (the reason is the message)."""


@dataclass
class ManipulationParams:
    """Timing and margins of the mode."""

    mask: tuple[bool, bool, bool, bool, bool, bool] = (True, True, True, True, True, True)  # shank axes
    shift_s: float = 1.5  # base shift onto (and back off) the support triangle [s]
    lower_m: float = 0.03  # the base lowers this much on three legs [m]
    margin_m: float = 0.05  # the CoM must be this far inside the support triangle [m]
    unload_s: float = 0.4  # normal-force ramp of the foot before it lifts, and after it lands [s]
    lift_m: float = 0.08  # first lift straight up [m]
    lift_s: float = 0.8
    place_s: float = 1.2  # back above the foothold [s]
    descend_mps: float = 0.05  # then down at this speed until contact
    touch_force_n: float = 20.0  # eq. 12 normal force that says the ground is there [N]
    reach_down_m: float = 0.05  # lowest search below the foothold before it is put down anyway
    max_target_step_m: float = 0.02  # a set_target further than this from the last one is refused
    max_target_turn_rad: float = 0.2
    foot_kp: float = 400.0
    foot_kd: float = 40.0
    knee_kp: float = 100.0  # the knee-branch task (set_knee), lowest priority
    knee_kd: float = 20.0
    hip_kd: float = 20.0  # the hip's free motion damped while manipulating (lowest priority) [1/s]
    settle_s: float = 0.3  # hold after each base move before the next phase [s]


def height_refusal(robot, kin, q: np.ndarray, foot: str, height: float) -> str:
    """Why ``foot`` cannot reach a target ``height`` above the ground from the stand ``q`` ("" if it can).

    The ground is z = 0; the foot reaches ``robot.leg_reach`` from its hip-flexion joint.
    """
    kin.compute(q, np.zeros(robot.nq - 1))
    hip_z = float(kin.frame_pose(robot.hip_frame(foot))[0][2])
    reach = robot.leg_reach[foot]
    if height <= hip_z + reach:
        return ""
    return (
        f"a target {height:.2f} m up is beyond {robot.name}'s {foot} foot "
        f"(its hip {hip_z:.2f} m up at the stand, the leg {reach:.2f} m long)"
    )


class ManipulationMode:
    """Drives ``ctrl`` through a manipulation with one foot.

    Args:
        robot: Robot description.
        ctrl: The whole-body controller (its base tasks are ``tasks['base']`` and, when
            present, ``tasks['base_rot']``).
        kin: The core's kinematics (``_core.Kinematics``) for the estimated state.
        tasks: The controller's base task indices.
        foot: The manipulating foot (default: the robot's ``manipulator``).
        params: Mode parameters.
        normals: Contact normals of the feet (world); default +z.
    """

    def __init__(
        self,
        robot,
        ctrl,
        kin,
        tasks: dict[str, int],
        foot: str | None = None,
        params: ManipulationParams | None = None,
        normals: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.legs = robot.foot_names
        foot = robot.manipulator if foot is None else foot
        if foot not in self.legs:
            raise ValueError(f"unknown foot '{foot}' (valid: {', '.join(self.legs)})")
        self.robot, self.ctrl, self.kin = robot, ctrl, kin
        self.params = params or ManipulationParams()
        if len(self.params.mask) != 6 or not any(self.params.mask):
            raise ValueError("the shank task mask needs 6 flags, at least one set")
        self.foot = foot
        self.stance = [leg for leg in self.legs if leg != foot]
        self.base_tasks = [tasks[name] for name in ("base", "base_rot") if name in tasks]
        self.normals = {leg: np.array([0.0, 0.0, 1.0]) for leg in self.legs}
        if normals:
            self.normals.update({k: np.asarray(v, dtype=float) for k, v in normals.items()})
        # lifting and placing track the position only: a 3-DoF leg holding its shank's world
        # orientation while the foot rises rotates the base instead (measured: the base was
        # yanked up 3 cm and the QP failed within 0.25 s of a 6D lift); the chosen mask takes
        # over at the manipulation's start, with zero orientation error
        self.task = ctrl.add_task(foot, list(_POSITION), 0)
        p = self.params
        ctrl.set_task_gains(self.task, np.full(6, p.foot_kp), np.full(6, p.foot_kd))
        ctrl.set_task_active(self.task, False)
        # the knee's branch near the stretched leg: a lowest-priority joint task. Away from the
        # stretched knee the foot task leaves it no freedom; near it the controller's chain
        # filter hands the leg's bending mode over, and this task decides on which side of the
        # singularity the knee goes (measured in estop: without it, the knee bounced back or
        # crossed at random; without the filter, crossing made 160 N m torque steps)
        self.knee_task = ctrl.add_joint_task([robot.knee_joint(foot)], 3)
        ctrl.set_task_gains(self.knee_task, np.full(6, self.params.knee_kp), np.full(6, self.params.knee_kd))
        ctrl.set_task_active(self.knee_task, False)
        # the hip's free motion, damped while manipulating: a lowest-priority joint task, no
        # stiffness. With the leg along the hip's axis (a button 0.47-0.48 m up) the hip moves the
        # foot no more and the foot task leaves it free; it drifted at up to 1.3 rad/s, and as the
        # foot came back from the button the task whipped it to its limit at 7 rad/s (an 18° roll
        # on three legs, measured on the course). Away from that alignment it has no freedom left.
        self.hip_task = ctrl.add_joint_task([robot.legs[foot][0]], 3)
        ctrl.set_task_gains(self.hip_task, np.zeros(6), np.full(6, self.params.hip_kd))
        ctrl.set_joint_task_reference(self.hip_task, np.zeros(1), np.zeros(1), np.zeros(1))
        ctrl.set_task_active(self.hip_task, False)
        self.weight = 0.0  # m g [N], from M at start()
        self.state = "stand"
        self.reason = ""  # why the last request was refused or the mode returned early
        self._t0 = 0.0  # start time of the current phase
        self._stop_requested = False
        self.target_p = np.zeros(3)
        self.target_R = np.eye(3)
        self._v6, self._a6 = np.zeros(6), np.zeros(6)
        self._bv6, self._ba6 = np.zeros(6), np.zeros(6)  # base references (angular part zero)
        self._kin_ticks = 0
        self._c_B = np.zeros(3)
        self._quat_for = self._foot_quat_for = None
        self._prev_target, self._v_target = None, np.zeros(3)

    # ---------------------------------------------------------------- requests
    def start(self, t: float, q: np.ndarray, v: np.ndarray, feet_down: list[str]) -> None:
        """Begin a manipulation at time t from a stand.

        Raises:
            ManipulationRefused: Not standing on all four feet, the mode is busy, the base is
                moving, or the support triangle cannot hold the CoM with the margin.
        """
        if self.state != "stand":
            raise ManipulationRefused(f"manipulation already in progress (state '{self.state}')")
        missing = [leg for leg in self.legs if leg not in feet_down]
        if missing:
            raise ManipulationRefused(f"not standing on all four feet (in the air: {', '.join(missing)})")
        if np.linalg.norm(v[0:3]) > 0.05 or np.linalg.norm(v[3:6]) > 0.1:
            raise ManipulationRefused("the base is moving: stand still first")
        tri, target = self._support(q, v)
        r_in = _in_radius(tri)
        if r_in < self.params.margin_m + 0.01:
            raise ManipulationRefused(
                f"support triangle of {', '.join(self.stance)} too small: in-radius {r_in:.3f} m "
                f"for a {self.params.margin_m:.3f} m CoM margin"
            )
        self._stand_p = q[0:3].copy()
        self._stand_R = quat_matrix(q[3:7])
        self._foothold = self._foot_pos(self.foot)
        self._foot_R0 = self._foot_rot(self.foot)
        self._shift_p = target
        self._tri = tri
        self._enter("shift", t)
        self._from_p = self._stand_p.copy()
        self._base_ref, self._base_vel, self._base_acc = self._stand_p.copy(), np.zeros(3), np.zeros(3)
        self._stop_requested = False
        self.reason = ""

    def support_base(self, q: np.ndarray) -> np.ndarray:
        """Where ``start`` would shift the base from the stand ``q``: over the support triangle [m].

        The mode's schedule is left as it was (its mass-matrix refresh counts ticks).
        """
        ticks = self._kin_ticks
        try:
            return self._support(q, np.zeros(len(q) - 1))[1]
        finally:
            self._kin_ticks = ticks

    def _support(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The stance feet's support triangle (xy) and the base position with the CoM over its centroid."""
        self._kinematics(q, v, full=True)
        tri = np.array([self._foot_pos(leg)[:2] for leg in self.stance])
        target = tri.mean(axis=0) - self._com_offset_xy
        return tri, np.array([target[0], target[1], q[2] - self.params.lower_m])

    def stop(self) -> None:
        """Put the foot back and return to a stand, from any phase (a no-op when standing)."""
        self._stop_requested = True

    def set_target(self, position: np.ndarray, rotation: np.ndarray) -> None:
        """Shank target (world) while manipulating; only the mask's axes are tracked.

        Raises:
            ValueError: Not manipulating, non-finite values, not a rotation, or a step larger
                than ``max_target_step_m`` / ``max_target_turn_rad`` from the last target
                (the caller's mapping must rate-limit; a jump is never followed).
        """
        if self.state != "manipulate":
            raise ValueError(f"set_target needs the 'manipulate' state (now '{self.state}')")
        p = np.asarray(position, dtype=float)
        R = np.asarray(rotation, dtype=float)
        if p.shape != (3,) or R.shape != (3, 3) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(R))):
            raise ValueError("shank target must be a finite position (3,) and rotation (3, 3)")
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise ValueError("shank target rotation is not a rotation")
        step = float(np.linalg.norm(p - self.target_p))
        if step > self.params.max_target_step_m:
            raise ValueError(f"shank target jumps {step:.3f} m (limit {self.params.max_target_step_m} m)")
        turn = float(np.arccos(np.clip((np.trace(R @ self.target_R.T) - 1.0) / 2.0, -1.0, 1.0)))
        if turn > self.params.max_target_turn_rad:
            raise ValueError(
                f"shank target turns {turn:.3f} rad (limit {self.params.max_target_turn_rad} rad)"
            )
        self.target_p, self.target_R = p.copy(), R.copy()

    def set_knee(self, angle: float, rate: float = 0.0, acc: float = 0.0) -> None:
        """Steer the knee's branch while manipulating (``release_knee`` ends it).

        The knee reference (angle [rad], its rate and acceleration) of a path that crosses the
        stretched leg.

        Raises:
            ValueError: Not manipulating, or non-finite values.
        """
        if self.state != "manipulate":
            raise ValueError(f"set_knee needs the 'manipulate' state (now '{self.state}')")
        ref = np.array([angle, rate, acc], dtype=float)
        if not np.all(np.isfinite(ref)):
            raise ValueError("knee reference must be finite")
        self.ctrl.set_joint_task_reference(self.knee_task, ref[0:1], ref[1:2], ref[2:3])
        self.ctrl.set_task_active(self.knee_task, True)

    def release_knee(self) -> None:
        """No knee reference (the foot task alone decides the leg's configuration)."""
        self.ctrl.set_task_active(self.knee_task, False)

    # ---------------------------------------------------------------- state
    @property
    def lifted(self) -> bool:
        """The foot is out of the contact set."""
        return self.state in ("lift", "manipulate", "place")

    def feet_down(self) -> list[str]:
        """The controller's contact set."""
        return list(self.stance) if self.lifted else list(self.legs)

    def estimator_contacts(self) -> list[bool]:
        """Feet the state estimator may treat as fixed (``legs`` order)."""
        trusted = self.state not in ("lift", "manipulate", "place", "load")
        return [leg != self.foot or trusted for leg in self.legs]

    def force_estimate(self) -> np.ndarray:
        """Eq. 12 force the environment exerts on the foot (world) [N]; zero when it is down."""
        if not self.lifted:
            return np.zeros(3)
        return np.asarray(self.ctrl.force_estimate(self.task))[:3].copy()

    # ---------------------------------------------------------------- tick
    def update(self, t: float, dt: float, q: np.ndarray, v: np.ndarray) -> None:
        """References and contact changes for the tick at time t (does nothing when standing)."""
        if self.state == "stand":
            return
        p = self.params
        self._kinematics(q, v)
        elapsed = t - self._t0
        if self._stop_requested:
            self._stop_requested = False
            self._on_stop(t)
            elapsed = t - self._t0
        s = self.state
        if s == "shift":
            self._move_base(self._from_p, self._shift_p, elapsed, p.shift_s)
            if elapsed >= p.shift_s + p.settle_s:
                com = q[0:2] + self._com_offset_xy
                if _inside(com, self._tri, p.margin_m):
                    self._enter("unload", t)
                elif elapsed >= p.shift_s + 3.0:
                    self.reason = "the CoM did not reach the support triangle: back to a stand"
                    self._begin_unshift(t)
        elif s == "unload":
            self._hold_base(self._shift_p)
            frac = max(0.0, 1.0 - elapsed / p.unload_s)
            self._set_foot_bound(self.weight * frac)
            if elapsed >= p.unload_s:  # at zero force: the foot leaves the contact set
                self._set_contacts(self.stance)
                self._p_lift = self._foot_pos(self.foot)
                self.target_p, self.target_R = self._p_lift.copy(), self._foot_rot(self.foot)
                self._send_foot(self.target_p, np.zeros(3), np.zeros(3))
                self.ctrl.set_task_active(self.task, True)
                self._enter("lift", t)
        elif s == "lift":
            self._hold_base(self._shift_p)
            a, da, dda = min_jerk(elapsed, 0.0, p.lift_s)
            up = np.array([0.0, 0.0, p.lift_m])
            self.target_p = self._p_lift + a * up
            self._send_foot(self.target_p, da * up, dda * up)
            if elapsed >= p.lift_s:
                self.target_R = self._foot_rot(self.foot)
                self.ctrl.set_task_mask(self.task, list(p.mask))
                self._send_foot(self.target_p, np.zeros(3), np.zeros(3))
                self._prev_target, self._v_target = None, np.zeros(3)
                self._enter("manipulate", t)
        elif s == "manipulate":
            self._hold_base(self._shift_p)
            # the targets' velocity, fed forward (filtered finite difference): without it the
            # foot lagged a target moving at 0.25 m/s by kd v / kp = 2.5 cm (measured)
            if self._prev_target is not None and dt > 0.0:
                alpha = 1.0 - math.exp(-2.0 * math.pi * 20.0 * dt)
                self._v_target += alpha * ((self.target_p - self._prev_target) / dt - self._v_target)
            self._prev_target = self.target_p.copy()
            self._send_foot(self.target_p, self._v_target, np.zeros(3))
        elif s == "place":
            self._place(t, elapsed)
        elif s == "load":
            self._hold_base(self._shift_p)
            frac = min(1.0, elapsed / p.unload_s)
            self._set_foot_bound(self.weight * frac if frac < 1.0 else math.inf)
            if elapsed >= p.unload_s:
                self._begin_unshift(t)
        elif s == "unshift":  # from wherever the base reference is, with its velocity
            pos, vel, acc = _quintic(self._from, self._stand_p, elapsed, p.shift_s)
            self._send_base(pos, vel, acc)
            if elapsed >= p.shift_s + p.settle_s:
                self._enter("stand", t)

    def _place(self, t: float, elapsed: float) -> None:
        """Over the foothold, then down until the foot feels the ground (or is blocked, or deep)."""
        p = self.params
        self._hold_base(self._shift_p)
        above = self._foothold + np.array([0.0, 0.0, p.lift_m])
        if elapsed < p.place_s:
            a, da, dda = min_jerk(elapsed, 0.0, p.place_s)
            d = above - self._place_from
            self._send_foot(self._place_from + a * d, da * d, dda * d)
        else:
            depth = p.descend_mps * (elapsed - p.place_s)
            pos = above - np.array([0.0, 0.0, depth])
            f_n = float(self.force_estimate() @ self.normals[self.foot])
            self._touch = self._touch + 1 if f_n >= p.touch_force_n else 0
            blocked = self._foot_pos(self.foot)[2] - pos[2] > 0.015 and f_n > 0.5 * p.touch_force_n
            if self._touch >= 3 or blocked or depth >= p.lift_m + p.reach_down_m:
                self.ctrl.set_task_active(self.task, False)
                self._set_contacts(list(self.legs))
                self._set_foot_bound(0.0)
                self._enter("load", t)
            else:
                self._send_foot(pos, np.array([0.0, 0.0, -p.descend_mps]), np.zeros(3))

    # ---------------------------------------------------------------- pieces
    def _on_stop(self, t: float) -> None:
        s = self.state
        if s == "shift":
            self._begin_unshift(t)
        elif s == "unload":  # load back from the bound it has reached
            frac = max(0.0, 1.0 - (t - self._t0) / self.params.unload_s)
            self._enter("load", t - frac * self.params.unload_s)
        elif s in ("lift", "manipulate"):
            self.release_knee()
            self.ctrl.set_task_mask(self.task, list(_POSITION))
            self._place_from = self.target_p.copy()
            self._touch = 0
            self._enter("place", t)

    def _begin_unshift(self, t: float) -> None:
        # the reference's position, velocity and acceleration now: a stop mid-shift turns the
        # base round without a jump in its commanded acceleration (measured with a fresh
        # min-jerk from rest instead: a 8.8 N m torque step)
        self._from = (self._base_ref.copy(), self._base_vel.copy(), self._base_acc.copy())
        self._enter("unshift", t)

    def _enter(self, state: str, t: float) -> None:
        self.state, self._t0 = state, t
        # while the foot is off the ground the relaxed QP leaves its leg to its task (free, it
        # swung the hip to its limit to push the base about: ``relaxed_keeps_swing``)
        self.ctrl.relaxed_keeps_swing = state in ("lift", "manipulate", "place")
        self.ctrl.set_task_active(self.hip_task, state == "manipulate")

    def _kinematics(self, q: np.ndarray, v: np.ndarray, full: bool = False) -> None:
        # poses every tick; M (for the CoM, which moves slowly relative to the base) at 50 Hz
        kin = self.kin
        self._kin_ticks += 1
        if full or self._kin_ticks % 8 == 1:
            kin.compute(q, v)
            M = np.asarray(kin.mass_matrix())
            self._c_B = np.array([M[1, 5], M[2, 3], M[0, 4]]) / M[0, 0]  # CoM from the base origin
            self.weight = float(M[0, 0]) * 9.81
        else:
            kin.compute_motion(q, v)
        self._com_offset_xy = (quat_matrix(q[3:7]) @ self._c_B)[:2]

    def _foot_pos(self, leg: str) -> np.ndarray:
        return np.asarray(self.kin.frame_pose(leg)[0], dtype=float).copy()

    def _foot_rot(self, leg: str) -> np.ndarray:
        return np.asarray(self.kin.frame_pose(leg)[1], dtype=float).copy()

    def _move_base(self, p_from, p_to, elapsed, duration) -> None:
        a, da, dda = min_jerk(elapsed, 0.0, duration)
        d = p_to - p_from
        self._send_base(p_from + a * d, da * d, dda * d)

    def _hold_base(self, p) -> None:
        self._send_base(p, np.zeros(3), np.zeros(3))

    def _send_base(self, p, vel, acc) -> None:
        self._base_ref = np.asarray(p, dtype=float).copy()
        self._base_vel, self._base_acc = (
            np.asarray(vel, dtype=float).copy(),
            np.asarray(acc, dtype=float).copy(),
        )
        if self._quat_for is not self._stand_R:  # the orientation reference changes only at start()
            self._quat_for, self._stand_quat = self._stand_R, quat_xyzw(self._stand_R)
        v6, a6 = self._bv6, self._ba6
        v6[0:3], a6[0:3] = vel, acc
        for i in self.base_tasks:
            self.ctrl.set_task_reference(i, self._base_ref, self._stand_quat, v6, a6)

    def _send_foot(self, p, vel, acc) -> None:
        self._v6[0:3], self._a6[0:3] = vel, acc
        if self._foot_quat_for is not self.target_R:
            self._foot_quat_for, self._foot_quat = self.target_R, quat_xyzw(self.target_R)
        self.ctrl.set_task_reference(self.task, p, self._foot_quat, self._v6, self._a6)

    def _set_contacts(self, names: list[str]) -> None:
        self.ctrl.set_contacts(names)
        self.ctrl.set_contact_normals(np.array([self.normals[n] for n in names]))

    def _set_foot_bound(self, f_max: float) -> None:
        # bounds are set only while all four feet are contacts (``legs`` order)
        self.ctrl.set_max_normal_force(self.legs.index(self.foot), max(f_max, 0.0))


_POSITION = (True, True, True, False, False, False)


def _quintic(start, p1: np.ndarray, t: float, T: float):
    """Quintic from (p0, v0, a0) = start to p1 at rest over T: position, velocity, acceleration at t."""
    p0, v0, a0 = start
    t = min(max(t, 0.0), T)
    d = p1 - p0
    # p(τ) = p0 + v0 t + a0 t²/2 + c3 t³ + c4 t⁴ + c5 t⁵ with p(T) = p1, v(T) = a(T) = 0
    c3 = (20 * d - 12 * v0 * T - 3 * a0 * T * T) / (2 * T**3)
    c4 = (-30 * d + 16 * v0 * T + 3 * a0 * T * T) / (2 * T**4)
    c5 = (12 * d - 6 * v0 * T - a0 * T * T) / (2 * T**5)
    pos = p0 + v0 * t + a0 * t * t / 2 + c3 * t**3 + c4 * t**4 + c5 * t**5
    vel = v0 + a0 * t + 3 * c3 * t * t + 4 * c4 * t**3 + 5 * c5 * t**4
    acc = a0 + 6 * c3 * t + 12 * c4 * t * t + 20 * c5 * t**3
    return pos, vel, acc


def _in_radius(tri: np.ndarray) -> float:
    a, b, c = tri
    per = np.linalg.norm(b - c) + np.linalg.norm(c - a) + np.linalg.norm(a - b)
    area2 = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    return float(area2 / per)


def _inside(p: np.ndarray, tri: np.ndarray, margin: float) -> bool:
    _, inside = _core.closest_in_triangle(np.asarray(p, dtype=float), np.asarray(tri, dtype=float), margin)
    return bool(inside)
