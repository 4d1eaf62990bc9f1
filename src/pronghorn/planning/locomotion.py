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

from dataclasses import dataclass

import numpy as np

from pronghorn.estimation.terrain import TerrainEstimator
from pronghorn.planning.footstep import VelocityLimits, clamp_command, raibert_foothold
from pronghorn.planning.gait import GAITS, Gait, GaitScheduler, swing_profile
from pronghorn.scenarios.base import quat_xyzw, rot_exp

__all__ = ["LocomotionPlanner", "LocomotionParams"]

LEGS = ("LF", "LH", "RF", "RH")
ZERO6 = np.zeros(6)


@dataclass
class LocomotionParams:
    """Tunable parameters (runtime-changeable through ``LocomotionPlanner.set``)."""

    base_height: float = 0.50  # above the terrain [m]
    shift_omega: float = 8.0  # natural frequency of the base shift filter [rad/s]
    margin: float = 0.04  # CoM margin inside the support triangle [m]
    foot_kp: float = 400.0
    foot_kd: float = 40.0


class LocomotionPlanner:
    """Drives ``ctrl`` (a core WholeBodyController) from a gait and a velocity command."""

    def __init__(self, robot, ctrl, kin, q0: np.ndarray, gait: Gait | None = None) -> None:
        self.robot, self.ctrl, self.kin = robot, ctrl, kin
        self.params = LocomotionParams()
        self.sched = GaitScheduler(gait or GAITS["stand"]())
        self.terrain = TerrainEstimator()
        self.cmd = np.zeros(3)
        self.cmd_clamped = False
        self.limits = VelocityLimits(vx=0.2, vy=0.1, wz=0.3)
        kin.compute(q0, np.zeros(18))
        self.base_p = np.array(kin.frame_pose("base")[0])
        R0 = np.array(kin.frame_pose("base")[1])
        self.yaw = float(np.arctan2(R0[1, 0], R0[0, 0]))
        self.anchor = {leg: np.array(kin.frame_pose(leg)[0]) for leg in LEGS}
        # nominal stance points relative to the base, in the base's yaw frame
        self.nominal_B = {leg: self._yaw_R().T @ (self.anchor[leg] - self.base_p) for leg in LEGS}
        for leg in LEGS:  # footholds are the ground points under the sphere centres
            self.terrain.add_foothold(leg, self.anchor[leg] - np.array([0.0, 0.0, robot.contact(leg).radius]))
        self.ref_xy = self.base_p[:2].copy()  # filtered base reference, its velocity, the commanded path
        self.ref_vel = np.zeros(2)
        self.path_xy = self.ref_xy.copy()
        self.stance = dict.fromkeys(LEGS, True)
        self.swing: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}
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
        """Base velocity command (base yaw frame); returns True when it was clamped."""
        self.cmd, self.cmd_clamped = clamp_command([vx, vy, wz], self.limits)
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
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def update(self, t: float, dt: float, q: np.ndarray, v: np.ndarray) -> None:
        """Set the controller's contacts and references for the tick at time t."""
        self.sched.update(t)
        phases = self.sched.phases(t)
        g = self.sched.gait
        self.kin.compute(q, v)
        base_W = np.array(self.kin.frame_pose("base")[0])
        R_WB = np.array(self.kin.frame_pose("base")[1])
        v_W = R_WB @ v[0:3]
        # command integration (reference pose)
        Ryaw = self._yaw_R()
        v_cmd_W = Ryaw @ np.array([self.cmd[0], self.cmd[1], 0.0])
        self.yaw += self.cmd[2] * dt
        changed = False
        for leg in LEGS:
            ph = phases[leg]
            if self.stance[leg] and not ph.stance:  # lift-off
                p0 = np.array(self.kin.frame_pose(leg)[0])
                # the terrain learns from footholds at lift-off, after a whole stance on the
                # ground (at a scheduled touchdown a late foot may still be above it, and a
                # tilted estimate then tilts the base and the next landings: it grew to 2° at a trot)
                self.terrain.add_foothold(leg, p0 - np.array([0.0, 0.0, self.robot.contact(leg).radius]))
                nominal = base_W + Ryaw @ self.nominal_B[leg]
                nominal[2] = self.terrain.plane.height(nominal[0], nominal[1])
                cmd_W = np.array([v_cmd_W[0], v_cmd_W[1], self.cmd[2]])
                p1 = raibert_foothold(
                    nominal,
                    base_W,
                    v_W,
                    cmd_W,
                    g.duty * g.period,
                    g.swing_time,
                    self.terrain.plane,
                    reach=0.2,
                )
                p1[2] += self.robot.contact(leg).radius  # sphere centre above the ground
                self.swing[leg] = (p0, p1, g.swing_time)
                self.stance[leg] = False
                self.ctrl.set_task_active(self.tasks[leg], True)
                changed = True
            elif not self.stance[leg] and ph.stance:  # touchdown (scheduled)
                self.stance[leg] = True
                self.ctrl.set_task_active(self.tasks[leg], False)
                self.anchor[leg] = np.array(self.kin.frame_pose(leg)[0])
                self.swing.pop(leg, None)
                changed = True
            if not self.stance[leg]:
                p0, p1, T = self.swing[leg]
                pos, vel, acc = swing_profile(p0, p1, g.step_height, ph.swing_phase, T)
                self.ctrl.set_task_reference(
                    self.tasks[leg], pos, np.array([0, 0, 0, 1.0]), np.r_[vel, 0, 0, 0], np.r_[acc, 0, 0, 0]
                )
        if changed:
            self.ctrl.set_contacts([leg for leg in LEGS if self.stance[leg]])
        self._base_reference(t, dt, phases, v_cmd_W)

    def _base_reference(self, t, dt, phases, v_cmd_W) -> None:
        # The commanded path moves a "nominal" point; in a static walk the base target is the
        # point of the next support triangle, shrunk by the margin, closest to it; a critically
        # damped second-order filter makes the reference smooth (velocity and acceleration).
        self.path_xy = self.path_xy + v_cmd_W[:2] * dt
        target = self.path_xy
        if self.sched.gait.name == "static_walk":
            nxt = min(LEGS, key=lambda leg: 0.0 if not self.stance[leg] else phases[leg].time_to_liftoff)
            tri = np.array([self.anchor[leg][:2] for leg in LEGS if leg != nxt])
            target = _closest_in_triangle(target, tri, self.params.margin)
        w = self.params.shift_omega
        vel = self.ref_vel
        acc = w * w * (target - self.ref_xy) + 2 * w * (v_cmd_W[:2] - vel)
        vel = vel + acc * dt
        self.ref_xy = self.ref_xy + vel * dt
        self.ref_vel = vel
        z = self.terrain.plane.height(self.ref_xy[0], self.ref_xy[1]) + self.params.base_height
        p_ref = np.array([self.ref_xy[0], self.ref_xy[1], z])
        n = np.asarray(self.terrain.plane.normal)
        tilt = np.cross([0.0, 0.0, 1.0], n)
        R_ref = (
            rot_exp(tilt * np.arcsin(min(np.linalg.norm(tilt), 1.0)) / max(np.linalg.norm(tilt), 1e-12))
            @ self._yaw_R()
        )
        vref = np.r_[vel, 0.0, 0.0, 0.0, self.cmd[2]]
        aref = np.r_[acc, 0.0, 0.0, 0.0, 0.0]
        for name in ("base", "base_rot"):
            self.ctrl.set_task_reference(self.tasks[name], p_ref, quat_xyzw(R_ref), vref, aref)


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _closest_in_triangle(p: np.ndarray, tri: np.ndarray, margin: float) -> np.ndarray:
    """Closest point to p inside triangle ``tri`` (3 × 2) with every edge moved inward by ``margin``."""
    # shrink: every edge moves inward by the margin when the triangle is scaled about its
    # incentre by (r − margin)/r, r the in-radius (the incentre is r away from all edges)
    side = np.array(
        [np.linalg.norm(tri[(k + 1) % 3] - tri[(k + 2) % 3]) for k in range(3)]
    )  # opposite vertex k
    c = (side[:, None] * tri).sum(axis=0) / side.sum()
    area = 0.5 * abs(_cross2(tri[1] - tri[0], tri[2] - tri[0]))
    r_in = 2 * area / side.sum()
    scale = max(r_in - margin, 0.0) / r_in
    t = c + scale * (tri - c)

    # inside test with barycentric signs; otherwise project on the nearest edge
    def inside(q):
        s = [_cross2(t[(k + 1) % 3] - t[k], q - t[k]) for k in range(3)]
        return all(x >= 0 for x in s) or all(x <= 0 for x in s)

    if inside(p):
        return p
    best, best_d = c, np.inf
    for k in range(3):
        a, b = t[k], t[(k + 1) % 3]
        u = np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-12), 0.0, 1.0)
        q = a + u * (b - a)
        d = np.linalg.norm(p - q)
        if d < best_d:
            best, best_d = q, d
    return best
