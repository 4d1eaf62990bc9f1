"""Locomotion planner: gait schedule → footholds, swing references, base reference, contact set.

Each control tick it hands the whole-body controller its contact set and task references:

- stance feet are contacts; a swinging foot is a 3D point task at the top level
  (``swing_profile`` from lift-off to a Raibert foothold on the terrain plane);
- the base position follows the command and, in a static walk, is drawn toward the
  centroid of the support triangle of the next leg to swing, so the CoM is inside it
  before that leg lifts; the base height is kept above the terrain plane;
- the base orientation follows the commanded yaw and the terrain's inclination.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pronghorn.estimation.terrain import TerrainEstimator, gradient_normal, line_fit
from pronghorn.planning.contact import ContactDetector, ContactState, DetectorParams
from pronghorn.planning.footstep import VelocityLimits, clamp_command, raibert_foothold
from pronghorn.planning.gait import GAITS, Gait, GaitScheduler, swing_profile
from pronghorn.scenarios.base import quat_xyzw, rot_exp

__all__ = ["LocomotionPlanner", "LocomotionParams"]

LEGS = ("LF", "LH", "RF", "RH")


@dataclass
class LocomotionParams:
    """Tunable parameters (runtime-changeable through ``LocomotionPlanner.set``)."""

    base_height: float = 0.50  # above the terrain [m]
    # natural frequency of the base shift filter [rad/s]; at 8 the walk slipped up to 24 mm
    # and had QP failures (10 seeds), at 4 it is slower (0.09 m/s average for 0.15 commanded)
    shift_omega: float = 4.0
    margin: float = 0.04  # the base shift aims the CoM this far inside the support triangle [m]
    liftoff_margin: float = 0.03  # a foot unloads only with the CoM this far inside the others [m]
    foot_kp: float = 400.0
    foot_kd: float = 40.0
    load_ramp_max: float = 0.15  # longest loading/unloading ramp of a foot [s]
    reach_speed: float = 0.15  # a late foot keeps reaching down at this speed [m/s]
    reach_depth: float = 0.08  # ... by at most this much below its planned foothold [m]
    block_depth: float = 0.015  # a late foot this far above its reference is on the ground [m]
    late_wait_s: float = 0.5  # longest wait for a late foot in a static walk [s]
    late_wait_trot_s: float = 0.01  # ... in a trot [s]
    horizontal_end: float = 0.85  # swing phase at which the foot is over its foothold
    settle_s: float = 0.08  # the estimator trusts a stance foot this long after touchdown [s]
    touchdown_depth: float = 0.005  # the swing aims this far below the expected ground [m]
    step_normal_min: float = 0.05  # shortest step that measures the slope under a foot [m]


class LocomotionPlanner:
    """Drives ``ctrl`` (a core WholeBodyController) from a gait and a velocity command."""

    def __init__(
        self,
        robot,
        ctrl,
        kin,
        q0: np.ndarray,
        gait: Gait | None = None,
        detector: DetectorParams | None = None,
    ) -> None:
        self.robot, self.ctrl, self.kin = robot, ctrl, kin
        self.params = LocomotionParams()
        self.sched = GaitScheduler(gait or GAITS["stand"]())
        self.terrain = TerrainEstimator(history=1)  # the latest foothold of each foot
        self.cmd = np.zeros(3)
        self.cmd_clamped = False
        self._last_raw = None
        self.limits = VelocityLimits(vx=0.2, vy=0.1, wz=0.3)
        kin.compute(q0, np.zeros(18))
        self.base_p = np.array(kin.frame_pose("base")[0])
        R0 = np.array(kin.frame_pose("base")[1])
        self.yaw = float(np.arctan2(R0[1, 0], R0[0, 0]))
        self.anchor = {leg: np.array(kin.frame_pose(leg)[0]) for leg in LEGS}
        # nominal stance points relative to the base, in the base's yaw frame
        self.nominal_B = {leg: self._yaw_R().T @ (self.anchor[leg] - self.base_p) for leg in LEGS}
        self._anchor_xy = {leg: (float(self.anchor[leg][0]), float(self.anchor[leg][1])) for leg in LEGS}
        for leg in LEGS:  # footholds are the ground points under the sphere centres
            self.terrain.add_foothold(leg, self.anchor[leg] - np.array([0.0, 0.0, robot.contact(leg).radius]))
        self.ref_xy = self.base_p[:2].copy()  # filtered base reference, its velocity, the commanded path
        self.ref_vel = np.zeros(2)
        self.path_xy = self.ref_xy.copy()
        self.stance = dict.fromkeys(LEGS, True)
        self.swing: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}
        # an on-time arrival needs 25 N: the eq. 12 estimate of a foot decelerating in the air
        # reached 18 N over 3 ticks above a mis-estimated platform, 4 cm up (measured)
        self.detector = ContactDetector(
            list(LEGS), detector or DetectorParams(confirm_ticks=3, arrive_force=25.0)
        )
        self.clock = 0.0  # schedule time; stops while a foot is late
        self.waiting = False
        self.holding = False  # the static walk waits for the CoM before unloading a foot
        self._sched_stance = dict.fromkeys(LEGS, True)
        self.t_down = dict.fromkeys(LEGS, -math.inf)
        self._late_time = dict.fromkeys(LEGS, 0.0)
        self._com_offset_xy = np.zeros(2)
        self._c_B = np.zeros(3)
        self._ticks = 0
        self._phases = None  # the schedule of the last tick
        self._quat_key = None
        self._quat_ref = _QUAT_ID
        self._v6, self._a6 = np.zeros(6), np.zeros(6)  # swing references (angular part zero)
        self._f_max_sent: dict[int, float] = {}  # normal-force bounds the controller holds
        self._reach_ref: dict[str, np.ndarray] = {}  # reaching-down reference of late feet
        self._radius = {leg: robot.contact(leg).radius for leg in LEGS}
        self._normal = np.array([0.0, 0.0, 1.0])
        self.foot_normal = {leg: self._normal.copy() for leg in LEGS}
        self._tilt_for = None
        self._tilt_R = np.eye(3)
        self.weight = float(np.asarray(kin.mass_matrix())[0, 0]) * 9.81
        self.tasks = {}
        kp, kd = np.full(6, 100.0), np.full(6, 20.0)
        self.tasks["base"] = ctrl.add_task("base", [True, True, True, False, False, False], 1)
        self.tasks["base_rot"] = ctrl.add_task("base", [False, False, False, True, True, True], 2)
        for name in ("base", "base_rot"):
            ctrl.set_task_gains(self.tasks[name], kp, kd)
        for leg in LEGS:
            i = ctrl.add_task(leg, [True, True, True, False, False, False], 0)
            ctrl.set_task_gains(i, np.full(6, self.params.foot_kp), np.full(6, self.params.foot_kd))
            ctrl.set_task_active(i, False)
            self.tasks[leg] = i
        ctrl.set_contacts(list(LEGS))

    # ---------------------------------------------------------------- interface
    def set_command(self, vx: float, vy: float, wz: float) -> bool:
        """Base velocity command (base yaw frame); returns True when it was clamped.

        Raises:
            ValueError: On NaN/Inf (the last valid command is kept).
        """
        last = self._last_raw  # validate and clamp only when the command or the limits change
        if last is None or last[3] is not self.limits or (vx, vy, wz) != last[:3]:
            self.cmd, self.cmd_clamped = clamp_command([vx, vy, wz], self.limits)
            self._last_raw = (vx, vy, wz, self.limits)
        return self.cmd_clamped

    def request_gait(self, gait: Gait) -> None:
        """Change gait at the next all-feet-down instant."""
        self.sched.request(gait)

    def set(self, **changes) -> None:
        """The runtime-parameter interface (console, missions): one call, validated, atomic.

        Keys: ``mu`` (controller friction coefficient, applied now), ``gait`` (``stand``,
        ``static_walk``, ``trot``; at the next all-feet-down instant), ``velocity``
        ((v_x, v_y, ω_z), clamped to the gait's limits), ``step_height`` (from the next swing),
        ``base_height``. An unknown key or a bad value raises ValueError and changes nothing.
        """
        valid = {"mu", "gait", "velocity", "step_height", "base_height"}
        unknown = set(changes) - valid
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)} (valid: {', '.join(sorted(valid))})")
        # validate everything first, then apply
        mu = changes.get("mu")
        if mu is not None and not (np.isfinite(mu) and 0.0 < mu <= 10.0):
            raise ValueError(f"mu must be in (0, 10], got {mu}")
        gait = None
        if "gait" in changes or "step_height" in changes:
            base = self.sched.pending or self.sched.gait
            name = changes.get("gait", base.name)
            if name not in GAITS:
                raise ValueError(f"unknown gait '{name}' (valid: {', '.join(GAITS)})")
            gait = GAITS[name]() if name != base.name else base
            if "step_height" in changes:
                gait = Gait(gait.name, gait.period, gait.duty, gait.offsets, float(changes["step_height"]))
        velocity = None
        if "velocity" in changes:
            velocity = np.asarray(changes["velocity"], dtype=float)
            if velocity.shape != (3,) or not np.all(np.isfinite(velocity)):
                raise ValueError("velocity must be three finite values (v_x, v_y, ω_z)")
        height = changes.get("base_height")
        if height is not None and not (np.isfinite(height) and 0.25 <= height <= 0.65):
            raise ValueError(f"base_height must be in [0.25, 0.65] m, got {height}")
        if mu is not None:
            self.ctrl.mu = float(mu)
        if gait is not None:
            self.sched.request(gait)
        if velocity is not None:
            self.set_command(*velocity)
        if height is not None:
            self.params.base_height = float(height)

    # ---------------------------------------------------------------- tick
    def _yaw_R(self) -> np.ndarray:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def _ramp_time(self) -> float:
        """Loading/unloading ramp of a foot [s]: 40 % of a static walk's four-feet phase, ≤ 0.15 s."""
        g = self.sched.gait
        if g.name == "static_walk":
            overlap = g.period / 4.0 - g.swing_time
        else:  # a trot's four-feet phase is ~25 ms: ramps there cost more than they give
            return 0.0  # (measured: 1 QP failure and 623 relaxed ticks with, 0 and 456 without)
        return float(min(self.params.load_ramp_max, max(0.4 * overlap, 0.0)))

    def update(self, t: float, dt: float, q: np.ndarray, v: np.ndarray) -> None:
        """Set the controller's contacts and references for the tick at time t.

        The schedule runs on the planner's own clock, which stops while a foot is late
        (scheduled down, no ground found yet): the other legs wait for it.
        """
        # a static walk waits up to late_wait_s for a late foot; a trot's timing is its
        # balance, so a late foot is put down almost at once (measured: waiting 0.3 s for
        # a late trot foot fell in 2.6 s; letting it reach down while the trot goes on fell
        # in 9 of 10 seeds)
        late_s = self.params.late_wait_s if self.sched.gait.name != "trot" else self.params.late_wait_trot_s
        self.detector.max_late_ticks = max(1, int(round(late_s / dt)))
        self.waiting = any(s is ContactState.LATE for s in self.detector.state.values())
        self.holding = not self.waiting and self._hold_for_balance(q, dt)
        if not (self.waiting or self.holding):
            self.clock += dt
        tc = self.clock
        if self.sched.update(tc):
            self._sched_stance = dict.fromkeys(LEGS, True)
        phases = self.sched.phases(tc)
        self._phases = phases
        g = self.sched.gait
        kin = self.kin
        kin.compute(q, v)
        base_W = q[0:3]
        R_WB = _quat_matrix(q[3:7])
        self._ticks += 1
        if self._ticks % 8 == 1:  # the CoM moves slowly relative to the base: 50 Hz is enough
            # CoM relative to the base origin from M's linear-angular block, m [c]×ᵀ in base axes
            M = np.asarray(kin.mass_matrix())
            self._c_B = np.array([M[1, 5], M[2, 3], M[0, 4]]) / M[0, 0]
        self._com_offset_xy = (R_WB @ self._c_B)[:2]
        v_W = R_WB @ v[0:3]
        Ryaw = self._yaw_R()
        v_cmd_W = Ryaw @ np.array([self.cmd[0], self.cmd[1], 0.0])
        self.yaw += self.cmd[2] * dt
        plane = self.terrain.plane
        n = self._normal
        changed = False
        for leg in LEGS:
            ph = phases[leg]
            was_scheduled = self._sched_stance[leg]
            self._sched_stance[leg] = ph.stance
            if self.stance[leg]:
                if was_scheduled and not ph.stance:  # lift-off (scheduled)
                    self._lift_off(leg, base_W, v_W, v_cmd_W, Ryaw, g)
                    changed = True
                continue
            # swinging, or late: contact evidence from the foot's force estimate (eq. 12),
            # its speed and its clearance above the terrain estimate
            p_foot = np.asarray(kin.frame_pose(leg)[0])
            w = kin.frame_velocity(leg)
            speed = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
            force = self.ctrl.force_estimate(self.tasks[leg])
            nx, ny, nz = n[0], n[1], n[2]
            f_n = float(force[0] * nx + force[1] * ny + force[2] * nz)
            radius = self._radius[leg]
            clearance = float(p_foot[0] * nx + p_foot[1] * ny + p_foot[2] * nz - plane.offset - radius)
            # a late foot that stays above its reaching-down reference is stopped by the ground
            # (the force estimate builds slowly there: the top-priority foot task lifts the body
            # instead, measured 10–30 N after 0.5 s while the reference was 7 cm below)
            ref = self._reach_ref.get(leg)
            # (with at least force_off: a leg stretched to its reach limit also stops short of its
            # reference, in the air — measured on the slope's crest, 10 cm above the ramp)
            blocked = (
                ref is not None
                and float(n @ (p_foot - ref)) > self.params.block_depth
                and f_n >= self.detector.params.force_off
            )
            state = self.detector.update(
                leg, ph.stance, 1.0 if ph.stance else ph.swing_phase, f_n, speed, clearance, blocked
            )
            if state is ContactState.STANCE:  # touchdown: early, on time or late
                self.stance[leg] = True
                self.ctrl.set_task_active(self.tasks[leg], False)
                previous = self.anchor[leg]
                self.anchor[leg] = p_foot
                self._anchor_xy[leg] = (float(p_foot[0]), float(p_foot[1]))
                self.swing.pop(leg, None)
                self._reach_ref.pop(leg, None)
                self.t_down[leg] = tc
                # the terrain learns from footholds the detector confirmed (force, or arrival
                # at the expected ground); the plane through the latest foothold of each foot
                self.terrain.add_foothold(leg, p_foot - self._normal * radius)
                self._normal = np.asarray(self.terrain.plane.normal, dtype=float)
                local = self.terrain.local_normal(p_foot - self._normal * radius)
                self.foot_normal[leg] = local if local is not None else self._step_normal(previous, p_foot)
                changed = True
                continue
            p0, p1, T = self.swing[leg]
            if state is ContactState.LATE:  # keep reaching down along the normal
                self._late_time[leg] += dt
                depth = min(self.params.reach_speed * self._late_time[leg], self.params.reach_depth)
                moving = depth < self.params.reach_depth
                pos = p1 - depth * n
                vel = -self.params.reach_speed * n if moving else np.zeros(3)
                acc = np.zeros(3)
                self._reach_ref[leg] = pos
            else:
                pos, vel, acc = swing_profile(
                    p0, p1, g.step_height, ph.swing_phase, T, self.params.horizontal_end
                )
            v6, a6 = self._v6, self._a6
            v6[0:3] = vel
            a6[0:3] = acc
            self.ctrl.set_task_reference(self.tasks[leg], pos, _QUAT_ID, v6, a6)
        if changed:
            self._apply_contacts()
        self._apply_force_limits(phases, tc)
        self._base_reference(dt, phases, v_cmd_W)

    def estimator_contacts(self) -> list[bool]:
        """Feet the state estimator may treat as fixed, in ``LEGS`` order.

        A stance foot, once ``settle_s`` has passed since its touchdown: a landing sphere
        sinks into the soft ground and rises back out of it over the first ~0.1 s of stance
        (measured in MuJoCo at a trot: 5 mm down, then up again), and a filter that trusts
        the foot meanwhile reads the rise as the base sinking (its height drifted −1.3 cm/s,
        110 mm in 8 s). Until then the foot keeps its swing uncertainty and absorbs the motion.
        """
        settle = self.params.settle_s
        return [self.stance[leg] and self.clock - self.t_down[leg] >= settle for leg in LEGS]

    def _hold_for_balance(self, q: np.ndarray, dt: float) -> bool:
        """In a static walk, whether to hold the schedule before a foot starts to unload.

        A foot starts unloading ``_ramp_time()`` before its lift-off; it may only do so once
        the estimated CoM is inside the triangle of the three other feet with at least
        ``liftoff_margin`` (the issue's static-walk rule). Otherwise the schedule waits for
        the base shift (measured before this rule: a CoM 2.5 cm inside the edge with the
        base still accelerating put the ZMP on the edge, a stance foot unloaded to 0 N and
        lifted, and the next touchdown slipped by 1.3 m/s).
        """
        if self.sched.gait.name != "static_walk" or self.params.liftoff_margin <= 0.0:
            return False
        lead = self._ramp_time() + dt
        phases = self._phases if self._phases is not None else self.sched.phases(self.clock)
        com = None
        for leg in LEGS:
            if not (self.stance[leg] and self._sched_stance[leg]):
                continue
            if not lead - dt <= phases[leg].time_to_liftoff < lead:
                continue  # it does not start unloading within the next tick
            if com is None:
                com = q[0:2] + self._com_offset_xy
            others = [other for other in LEGS if other != leg and self.stance[other]]
            if len(others) != 3:
                return True  # a foot is still in the air: wait
            tri = [self._anchor_xy[other] for other in others]
            inside = _closest_in_triangle(com, tri, self.params.liftoff_margin)
            if math.hypot(inside[0] - com[0], inside[1] - com[1]) > 1e-9:
                return True
        return False

    def _lift_off(self, leg, base_W, v_W, v_cmd_W, Ryaw, g) -> None:
        p0 = np.asarray(self.kin.frame_pose(leg)[0])
        nominal = base_W + Ryaw @ self.nominal_B[leg]
        nominal[2] = self.terrain.plane.height(nominal[0], nominal[1])
        cmd_W = np.array([v_cmd_W[0], v_cmd_W[1], self.cmd[2]])
        p1 = raibert_foothold(
            nominal, base_W, v_W, cmd_W, g.duty * g.period, g.swing_time, self.terrain.plane, reach=0.2
        )
        local = self.terrain.local_height(p1[0], p1[1])
        if local is not None:  # where the ground bends the footholds know better than the plane
            p1[2] = local
        # sphere centre above the ground, aimed slightly into it so that a foot arriving
        # on time presses with a few newtons and the detector sees the contact at once
        p1 = p1 + self._normal * (self._radius[leg] - self.params.touchdown_depth)
        self.swing[leg] = (p0, p1, g.swing_time)
        self.stance[leg] = False
        self._late_time[leg] = 0.0
        self.detector.update(leg, False, 0.0, 0.0, 0.0)
        self.ctrl.set_task_active(self.tasks[leg], True)

    def _step_normal(self, p_prev: np.ndarray, p_new: np.ndarray) -> np.ndarray:
        """Surface normal under a foot that stepped from p_prev to p_new.

        The terrain plane averages all four feet, so on the way onto a ramp it is tilted
        by about half the ramp while the front feet already stand on it, and a friction
        pyramid about it lets a front foot slide down (measured: 20° ramp, plane at 10°,
        the foot slid off). The foot's own step measures the slope along its direction;
        the plane gives the slope across it.
        """
        fit = line_fit(np.array([p_prev, p_new], dtype=float), self._normal, self.params.step_normal_min)
        return self._normal.copy() if fit is None else gradient_normal(fit[1])

    def _apply_contacts(self) -> None:
        names = [leg for leg in LEGS if self.stance[leg]]
        self.ctrl.set_contacts(names)
        self._f_max_sent = {}  # set_contacts lifts every bound
        if names:  # friction pyramids about each foot's surface normal
            self.ctrl.set_contact_normals(np.array([self.foot_normal[leg] for leg in names]))

    def _apply_force_limits(self, phases, tc) -> None:
        """Load a foot gradually after touchdown and unload it before lift-off."""
        ramp = self._ramp_time()
        if ramp <= 0.0:
            return
        k = 0
        sent = self._f_max_sent
        for leg in LEGS:
            if not self.stance[leg]:
                continue
            load = (tc - self.t_down[leg]) / ramp
            unload = phases[leg].time_to_liftoff / ramp
            scale = min(load, unload)
            f_max = self.weight * scale if scale < 1.0 else math.inf
            if sent.get(k) != f_max:  # one binding call per change, not per tick
                self.ctrl.set_max_normal_force(k, f_max)
                sent[k] = f_max
            k += 1

    def _base_reference(self, dt, phases, v_cmd_W) -> None:
        # The commanded path moves a "nominal" point; in a static walk the base target is the
        # point of the next support triangle, shrunk by the margin, closest to it; a critically
        # damped second-order filter makes the reference smooth (velocity and acceleration).
        if self.waiting or self.holding:  # the commanded path waits too
            v_cmd_W = np.zeros(3)
        v_path = v_cmd_W[:2]
        self.path_xy = self.path_xy + v_path * dt
        target = self.path_xy
        if self.sched.gait.name == "static_walk":
            nxt = min(LEGS, key=lambda leg: 0.0 if not self.stance[leg] else phases[leg].time_to_liftoff)
            tri = [self._anchor_xy[leg] for leg in LEGS if leg != nxt]
            # the CoM, not the base origin, goes into the triangle: it sits 7 cm below the
            # base, 2.4 cm downhill of it on a 20° slope
            off = self._com_offset_xy
            com_target = target + off
            clamped = _closest_in_triangle(com_target, tri, self.params.margin)
            if clamped is not com_target:
                # the clamped target stands still: feeding the command's velocity forward drove
                # the reference 1.3 cm past the margin during swings (measured on the bridge)
                v_path = 0.0 * v_path
                target = clamped - off
        w = self.params.shift_omega
        (rx, ry), (vx, vy) = self.ref_xy.tolist(), self.ref_vel.tolist()  # floats: every tick
        tx, ty = float(target[0]), float(target[1])
        fx, fy = float(v_path[0]), float(v_path[1])
        ax = w * w * (tx - rx) + 2 * w * (fx - vx)
        ay = w * w * (ty - ry) + 2 * w * (fy - vy)
        vx, vy = vx + ax * dt, vy + ay * dt
        rx, ry = rx + vx * dt, ry + vy * dt
        self.ref_xy = np.array([rx, ry])
        self.ref_vel = np.array([vx, vy])
        n = self._normal
        # base origin at base_height along the normal above the terrain point under it
        z = self.terrain.plane.height(rx, ry) + self.params.base_height / n[2]
        p_ref = np.array([rx, ry, z])
        if n is not self._tilt_for:  # the tilt changes only with the terrain estimate
            self._tilt_for = n
            tilt = np.array([-n[1], n[0], 0.0])  # ẑ × n
            st = math.sqrt(tilt[0] ** 2 + tilt[1] ** 2)
            self._tilt_R = rot_exp(tilt * (math.asin(min(st, 1.0)) / st)) if st > 1e-12 else np.eye(3)
        key = (self.yaw, id(self._tilt_R))
        if key != self._quat_key:  # the orientation reference changes with yaw and terrain only
            self._quat_key = key
            self._quat_ref = quat_xyzw(self._tilt_R @ self._yaw_R())
        quat = self._quat_ref
        vref = np.array([vx, vy, 0.0, 0.0, 0.0, self.cmd[2]])
        aref = np.array([ax, ay, 0.0, 0.0, 0.0, 0.0])
        for name in ("base", "base_rot"):
            self.ctrl.set_task_reference(self.tasks[name], p_ref, quat, vref, aref)


_QUAT_ID = np.array([0.0, 0.0, 0.0, 1.0])


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    x, y, z, w = quat
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _closest_in_triangle(p: np.ndarray, tri: np.ndarray, margin: float) -> np.ndarray:
    """Closest point to p inside triangle ``tri`` (3 × 2) with every edge moved inward by ``margin``.

    Shrinking: every edge moves inward by the margin when the triangle is scaled about its
    incentre by (r − margin)/r, r the in-radius (the incentre is r away from all edges).
    Plain floats: this runs every control tick.
    """
    (ax, ay), (bx, by), (cx, cy) = tri.tolist() if isinstance(tri, np.ndarray) else tri
    px, py = float(p[0]), float(p[1])
    la = math.hypot(bx - cx, by - cy)  # side opposite vertex a
    lb = math.hypot(cx - ax, cy - ay)
    lc = math.hypot(ax - bx, ay - by)
    per = la + lb + lc
    ix, iy = (la * ax + lb * bx + lc * cx) / per, (la * ay + lb * by + lc * cy) / per
    area2 = abs((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))
    r_in = area2 / per
    k = max(r_in - margin, 0.0) / r_in
    t = [(ix + k * (x - ix), iy + k * (y - iy)) for x, y in ((ax, ay), (bx, by), (cx, cy))]
    signs = [
        (t[(i + 1) % 3][0] - t[i][0]) * (py - t[i][1]) - (t[(i + 1) % 3][1] - t[i][1]) * (px - t[i][0])
        for i in range(3)
    ]
    if all(x >= 0 for x in signs) or all(x <= 0 for x in signs):
        return p
    best, best_d = (ix, iy), math.inf
    for i in range(3):
        (x0, y0), (x1, y1) = t[i], t[(i + 1) % 3]
        ex, ey = x1 - x0, y1 - y0
        u = min(max(((px - x0) * ex + (py - y0) * ey) / max(ex * ex + ey * ey, 1e-24), 0.0), 1.0)
        qx, qy = x0 + u * ex, y0 + u * ey
        d = math.hypot(px - qx, py - qy)
        if d < best_d:
            best, best_d = (qx, qy), d
    return np.array(best)
