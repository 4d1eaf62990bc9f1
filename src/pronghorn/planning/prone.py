"""Prone mode: lie on the prongs and the rear feet, free both fore legs, and stand up again.

Phases: ``stand`` → ``lower`` (four feet; the torso pitches nose-down and descends on min-jerk
profiles until the prongs are estimated to touch: their kinematic height above the ground within
``touch_tol_m`` of their radius) → ``load`` (the prongs join the contact set at zero normal force,
and the fore feet's bounds ramp to zero as the prongs take their load) → ``prone`` (contacts:
prongs + rear feet; each fore leg follows a joint-space reference, ``set_fore_joints``; the torso
holds its orientation) → ``reach_down`` (the fore feet go back to their footholds and down until
the ground is felt) → ``unload`` (fore feet loaded, prongs unloaded) → ``rise`` (four feet; the
torso back to the stand pose) → ``stand``.

The contact set changes when the estimated contact says so (the prongs' and feet's kinematic
heights and the eq. 12 force of the fore feet), not at scheduled times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pronghorn.geometry import min_jerk, quat_matrix, quat_xyzw, rot_exp, rot_log

__all__ = ["ProneMode", "ProneParams", "ProneRefused", "PushStroke", "prone_refusal"]


class ProneRefused(ValueError):
    """A prone request that cannot be carried out now (the reason is the message)."""


@dataclass
class ProneParams:
    """Timing, heights and gains of the prone mode."""

    pitch: float = 0.15  # nose-down torso pitch lying down [rad]
    lower_s: float = 3.0  # stand → just above the ground [s]
    clearance_m: float = 0.03  # prongs this far above the ground at the end of the first descent
    descend_mps: float = 0.02  # then down at this speed until they touch
    touch_tol_m: float = 0.004  # prong estimated down within this of its radius [m]
    load_s: float = 0.6  # load transfer fore feet → prongs (and back) [s]
    foot_kp: float = 400.0
    foot_kd: float = 40.0
    place_s: float = 1.5
    touch_force_n: float = 20.0
    rise_s: float = 3.0
    # fore-leg joint gains (acceleration level): a leg's joint inertia is small, so pushing the
    # box's 20 N needs them stiff (measured: at 400/40 the knee stalled 0.24 rad short, the box
    # moved 0.258 m; at 3000/110, 0.306 m)
    joint_kp: float = 3000.0
    joint_kd: float = 110.0


def prone_refusal(robot) -> str:
    """Why ``robot`` cannot lie on its body at all ("" when it can: it has prongs)."""
    if robot.prongs:
        return ""
    return f"{robot.name} has no prongs (its description lists none): it cannot lie on its body"


class ProneMode:
    """Drives ``ctrl`` to lie on the prongs and back (base tasks ``tasks['base']``, ``tasks['base_rot']``).

    The feet (``legs``, ``fore``, ``hind``) and the ``prongs`` are the robot description's.
    """

    def __init__(self, robot, ctrl, kin, tasks: dict[str, int], params: ProneParams | None = None) -> None:
        self.robot, self.ctrl, self.kin = robot, ctrl, kin
        self.legs, self.fore, self.hind = robot.foot_names, robot.fore, robot.hind
        self.prongs = tuple(c.name for c in robot.prongs)
        self.params = params or ProneParams()
        self.base_pos_task = tasks["base"]
        self.base_rot_task = tasks.get("base_rot")
        p = self.params
        self.fore_tasks, self.joint_tasks = {}, {}
        self._joint_idx = {f: robot.leg_joints(f) for f in self.fore}
        for f in self.fore:
            i = ctrl.add_task(f, [True, True, True, False, False, False], 0)
            ctrl.set_task_gains(i, np.full(6, p.foot_kp), np.full(6, p.foot_kd))
            ctrl.set_task_active(i, False)
            self.fore_tasks[f] = i
            # prone, the fore legs move in joint space: the pushing posture (knee in front of
            # the hip) is reached over the top, through a singular leg a foot task cannot follow
            j = ctrl.add_joint_task(list(robot.legs[f]), 0)
            ctrl.set_task_gains(j, np.full(6, p.joint_kp), np.full(6, p.joint_kd))
            ctrl.set_task_active(j, False)
            self.joint_tasks[f] = j
        self.joint_targets: dict[str, tuple] = {}
        self.radius = {c.name: c.radius for c in robot.contact_points}
        self.state = "stand"
        self.targets: dict[str, np.ndarray] = {}
        self._t0 = 0.0
        self.contacts = list(self.legs)
        self._rise_requested = False
        self._quat_of: tuple[np.ndarray, np.ndarray] | None = None  # (R, its quaternion): the last base pose

    # ---------------------------------------------------------------- requests
    @property
    def refusal(self) -> str:
        """Why this robot cannot lie on its body at all ("" when it can)."""
        return prone_refusal(self.robot)

    def lie_down(self, t: float, q: np.ndarray, v: np.ndarray, feet_down: list[str]) -> None:
        """Begin lowering onto the prongs from a stand."""
        if self.refusal:
            raise ProneRefused(self.refusal)
        if self.state != "stand":
            raise ProneRefused(f"prone mode busy (state '{self.state}')")
        missing = [leg for leg in self.legs if leg not in feet_down]
        if missing:
            raise ProneRefused(f"not standing on all four feet (in the air: {', '.join(missing)})")
        if np.linalg.norm(v[0:3]) > 0.05:
            raise ProneRefused("the base is moving: stand still first")
        self.kin.compute(q, v)
        self.weight = float(np.asarray(self.kin.mass_matrix())[0, 0]) * 9.81  # m g, for the load ramps
        self._stand_p = q[0:3].copy()
        # level, at the stand's heading: a torso left rolled by the walk before (measured: 0.08 rad
        # after a trot) put one prong on the ground and kept the other 1.7 cm above it
        R0 = quat_matrix(q[3:7])
        yaw = math.atan2(R0[1, 0], R0[0, 0])
        self._stand_R = rot_exp(np.array([0.0, 0.0, yaw]))
        self._footholds = {leg: self._pos(leg) for leg in self.legs}
        R = rot_exp(np.array([0.0, self.params.pitch, 0.0])) @ self._stand_R
        # base height at which the prongs are clearance_m above the ground with the torso pitched
        prong_B = np.mean(
            [np.array(c.offset) for c in self.robot.contact_points if c.kind == "prong"], axis=0
        )
        ground = np.mean([self._footholds[leg][2] - self.radius[leg] for leg in self.legs])
        z = ground + self.radius[self.prongs[0]] + self.params.clearance_m - (R @ prong_B)[2]
        self._low_p = np.array([self._stand_p[0], self._stand_p[1], z])
        self._low_R = R
        self._enter("lower", t)

    def stand_up(self) -> None:
        """Return to a stand (from prone; ignored in other phases, which are on their way)."""
        self._rise_requested = True

    def set_fore_joints(self, foot: str, q, v=None, a=None) -> None:
        """A fore leg's joint reference (its three joints, base first) while prone, with its rates.

        Raises:
            ValueError: Not prone, an unknown foot, non-finite values, or a jump over 0.05 rad.
        """
        if self.state != "prone":
            raise ValueError(f"set_fore_joints needs the 'prone' state (now '{self.state}')")
        if foot not in self.fore:
            raise ValueError(f"unknown fore foot '{foot}' (valid: {', '.join(self.fore)})")
        q = np.asarray(q, dtype=float)
        v = np.zeros(3) if v is None else np.asarray(v, dtype=float)
        a = np.zeros(3) if a is None else np.asarray(a, dtype=float)
        if q.shape != (3,) or v.shape != (3,) or a.shape != (3,):
            raise ValueError("fore leg joint references must be three finite values each")
        values = q.tolist()
        if not all(map(math.isfinite, values + v.tolist() + a.tolist())):
            raise ValueError("fore leg joint references must be three finite values each")
        if max(abs(x - y) for x, y in zip(values, self.joint_targets[foot][0].tolist(), strict=True)) > 0.05:
            raise ValueError("fore leg joint reference jumps more than 0.05 rad")
        self.joint_targets[foot] = (q, v, a)

    # ---------------------------------------------------------------- state
    def estimator_contacts(self) -> list[bool]:
        """Feet the state estimator may treat as fixed (``legs`` order).

        The feet in contact, but not a fore foot while it takes its load back (``unload``): one put
        down on 3 ticks of force can still bounce and slide there, and a filter that trusted it
        turned that into heading (measured on the course: fore feet back up 7 cm and 6 cm sideways
        in the 0.6 s of unload, the yaw estimate 4.1° off and its gyro bias 0.004 rad/s; the climb
        after it then walked off the ramp's side). The hind feet fix the heading meanwhile.
        """
        settling = self.fore if self.state == "unload" else ()
        return [leg in self.contacts and leg not in settling for leg in self.legs]

    def fore_force(self, foot: str) -> np.ndarray:
        """Eq. 12 force on a fore foot (world) while its foot task is active [N]."""
        return np.asarray(self.ctrl.force_estimate(self.fore_tasks[foot]))[:3].copy()

    # ---------------------------------------------------------------- tick
    def update(self, t: float, dt: float, q: np.ndarray, v: np.ndarray) -> None:
        """References and contact changes for the tick at time t (nothing when standing)."""
        if self.state == "stand":
            return
        self.kin.compute_motion(q, v)  # poses only: the mass (for the ramps) is known since lie_down
        e = t - self._t0
        s = self.state
        if s == "lower":
            self._lower(t, e)
        elif s == "load":
            self._load(t, e, q)
        elif s == "prone":
            self._prone(t)
        elif s == "reach_down":
            self._reach_down(t, e)
        elif s == "unload":
            self._unload(t, e, q)
        elif s == "rise":
            self._rise(t, e)

    # ---------------------------------------------------------------- the phases
    def _lower(self, t: float, e: float) -> None:
        """Lower and pitch the torso until both prongs touch (or give up after 3 s more)."""
        p = self.params
        a, da, dda = min_jerk(e, 0.0, p.lower_s)
        d = self._low_p - self._stand_p
        w = rot_log(self._low_R @ self._stand_R.T)
        pos = self._stand_p + a * d
        if e > p.lower_s:
            pos = self._low_p - np.array([0.0, 0.0, p.descend_mps * (e - p.lower_s)])
            vel = np.array([0.0, 0.0, -p.descend_mps])
            self._base(pos, self._low_R, vel, _Z3, _Z3)
        else:
            self._base(pos, rot_exp(a * w) @ self._stand_R, da * d, dda * d, da * w)
        heights = [self._pos(n)[2] - self.radius[n] for n in self.prongs]
        if e > p.lower_s and max(heights) - self._ground() <= p.touch_tol_m:
            self._hold_p = pos.copy()
            self._set_contacts(list(self.legs) + list(self.prongs), bounds={n: 0.0 for n in self.prongs})
            self._enter("load", t)
        elif e > p.lower_s + 3.0:
            self._enter("rise", t)  # never touched: give up, stand again
            self._from_p, self._from_R = pos, self._low_R

    def _load(self, t: float, e: float, q: np.ndarray) -> None:
        """Move the weight from the fore feet to the prongs; then the fore legs go to joint tasks."""
        p = self.params
        self._hold()
        frac = min(e / p.load_s, 1.0)
        w = self.weight
        self._bounds({**{n: w * frac for n in self.prongs}, **{f: w * (1.0 - frac) for f in self.fore}})
        if e >= p.load_s:
            self._set_contacts(list(self.hind) + list(self.prongs))
            self.ctrl.set_task_active(self.base_pos_task, False)  # tied to the contacts
            for f in self.fore:
                jq = q[7 + np.array(self._joint_idx[f])]
                self.joint_targets[f] = (jq.copy(), np.zeros(3), np.zeros(3))
                self.ctrl.set_joint_task_reference(self.joint_tasks[f], *self.joint_targets[f])
                self.ctrl.set_task_active(self.joint_tasks[f], True)
            self._enter("prone", t)

    def _prone(self, t: float) -> None:
        """Lying on the prongs: the fore legs follow their joint references until a rise is asked."""
        self._hold()
        for f in self.fore:
            self.ctrl.set_joint_task_reference(self.joint_tasks[f], *self.joint_targets[f])
        if self._rise_requested:
            self._rise_requested = False
            for f in self.fore:  # back to foot tasks to find the ground
                self.ctrl.set_task_active(self.joint_tasks[f], False)
                self.targets[f] = self._pos(f)
                self._foot(f, self.targets[f])
                self.ctrl.set_task_active(self.fore_tasks[f], True)
            self._place_from = {f: self.targets[f].copy() for f in self.fore}
            self._touch = dict.fromkeys(self.fore, 0)
            self._down = set()
            self._enter("reach_down", t)

    def _reach_down(self, t: float, e: float) -> None:
        """Each fore foot over its foothold, then down until it feels the ground (3 ticks of force)."""
        p = self.params
        self._hold()
        for f in self.fore:
            if f in self._down:
                continue
            hold = self._footholds[f]
            above = hold + np.array([0.0, 0.0, 0.06])
            if e < p.place_s:
                a, da, _ = min_jerk(e, 0.0, p.place_s)
                self._foot(
                    f,
                    self._place_from[f] + a * (above - self._place_from[f]),
                    da * (above - self._place_from[f]),
                )
            else:
                depth = 0.05 * (e - p.place_s)
                target = above - np.array([0.0, 0.0, depth])
                f_n = float(self.fore_force(f)[2])
                self._touch[f] = self._touch[f] + 1 if f_n >= p.touch_force_n else 0
                if self._touch[f] >= 3 or depth > 0.1:
                    self._down.add(f)
                    self.ctrl.set_task_active(self.fore_tasks[f], False)
                else:
                    self._foot(f, target, np.array([0.0, 0.0, -0.05]))
        if len(self._down) == len(self.fore):
            self._set_contacts(list(self.legs) + list(self.prongs), bounds={f: 0.0 for f in self.fore})
            self._enter("unload", t)

    def _unload(self, t: float, e: float, q: np.ndarray) -> None:
        """The weight back from the prongs to the feet; then the rise starts from where the base is."""
        p = self.params
        self._hold()
        frac = min(e / p.load_s, 1.0)
        w = self.weight
        self._bounds({**{n: w * (1.0 - frac) for n in self.prongs}, **{f: w * frac for f in self.fore}})
        if e >= p.load_s:
            self._set_contacts(list(self.legs))
            self.ctrl.set_task_active(self.base_pos_task, True)
            self._from_p, self._from_R = q[0:3].copy(), quat_matrix(q[3:7])
            self._enter("rise", t)

    def _rise(self, t: float, e: float) -> None:
        """Back to the stand pose and heading (min-jerk), then standing."""
        p = self.params
        a, da, dda = min_jerk(e, 0.0, p.rise_s)
        d = self._stand_p - self._from_p
        w = rot_log(self._stand_R @ self._from_R.T)
        self._base(self._from_p + a * d, rot_exp(a * w) @ self._from_R, da * d, dda * d, da * w)
        if e >= p.rise_s + 0.3:
            self._enter("stand", t)

    # ---------------------------------------------------------------- pieces
    def _enter(self, state: str, t: float) -> None:
        self.state, self._t0 = state, t

    def _pos(self, frame: str) -> np.ndarray:
        return self.kin.frame_position(frame)

    def _ground(self) -> float:
        return float(np.mean([self._footholds[leg][2] - self.radius[leg] for leg in self.legs]))

    def _hold(self) -> None:
        """The base held where it lies (``_hold_p``, ``_low_R``), at rest."""
        self._base(self._hold_p, self._low_R, _Z3, _Z3, _Z3)

    def _base(self, p, R, v, a, w) -> None:
        cached = self._quat_of
        if cached is not None and cached[0] is R:  # the held pose, every tick while prone
            quat = cached[1]
        else:
            quat = quat_xyzw(R)
            self._quat_of = (R, quat)
        v6 = np.concatenate((v, w))
        a6 = np.concatenate((a, _Z3))
        self.ctrl.set_task_reference(self.base_pos_task, p, quat, v6, a6)
        if self.base_rot_task is not None:
            self.ctrl.set_task_reference(self.base_rot_task, p, quat, v6, a6)

    def _foot(self, f, p, v=None) -> None:
        v6 = np.zeros(6)
        if v is not None:
            v6[0:3] = v
        self.ctrl.set_task_reference(self.fore_tasks[f], p, _QID, v6, _Z6)

    def _set_contacts(self, names: list[str], bounds: dict[str, float] | None = None) -> None:
        self.ctrl.set_contacts(names)
        self.contacts = list(names)
        if bounds:
            self._bounds(bounds)

    def _bounds(self, bounds: dict[str, float]) -> None:
        for name, f_max in bounds.items():
            if name in self.contacts:
                self.ctrl.set_max_normal_force(
                    self.contacts.index(name), max(f_max, 0.0) if f_max < self.weight else math.inf
                )


_QID = np.array([0.0, 0.0, 0.0, 1.0])
_Z6 = np.zeros(6)
_Z3 = np.zeros(3)


class PushStroke:
    """One push of both fore legs while prone, in joint space (the right leg mirrors the first joint).

    Over the top to the knees-in-front posture, down in front of the box, out to push it (the
    feet reach ~0.97 m ahead of the base origin), hold, and back the same way: a box whose near
    face is ~0.68 m ahead of the standing robot's base moves ~0.3 m. Call ``step`` each tick
    while the mode is prone; it returns True once the stroke is over.
    """

    OVER = (0.30, 4.90, -2.28)
    READY = (0.45, 5.60, -1.90)
    PUSH = (0.35, 4.75, -0.10)
    LEGS_T = (
        ("over", 2.5),
        ("ready", 1.5),
        ("push", 3.0),
        ("hold", 0.5),
        ("ready", 2.0),
        ("over", 1.5),
        ("start", 2.5),
    )
    DURATION_S = sum(T for _, T in LEGS_T) + 0.3

    def __init__(self, mode: ProneMode) -> None:
        self.mode = mode
        self._t0: float | None = None
        self._start: dict[str, np.ndarray] = {}
        self._poses = {f: self._leg_poses(mode.robot.side(f)) for f in mode.fore}

    @classmethod
    def _leg_poses(cls, sign: float) -> dict[str, np.ndarray]:
        """The stroke's joint poses of one fore leg (``sign``: +1 left, -1 right, for the first joint)."""
        return {
            name: np.array([sign * pose[0], *pose[1:]])
            for name, pose in (("over", cls.OVER), ("ready", cls.READY), ("push", cls.PUSH))
        }

    def step(self, t: float) -> bool:
        """Set the fore legs' references for time t; True when the stroke has ended."""
        mode = self.mode
        if self._t0 is None:
            self._t0 = t
            self._start = {f: mode.joint_targets[f][0].copy() for f in mode.fore}
        e = t - self._t0
        for f in mode.fore:
            pose = {"start": self._start[f], **self._poses[f]}
            prev, s_ = self._start[f], e
            target, vel, acc = prev, np.zeros(3), np.zeros(3)
            for name, T in self.LEGS_T:
                goal = prev if name == "hold" else pose[name]
                if s_ <= T:
                    a, da, dda = min_jerk(s_, 0.0, T)
                    d = goal - prev
                    target, vel, acc = prev + a * d, da * d, dda * d
                    break
                s_ -= T
                prev = goal
                target, vel, acc = prev, np.zeros(3), np.zeros(3)
            mode.set_fore_joints(f, target, vel, acc)
        return e >= self.DURATION_S
