"""``estop``: walk up to a panel, stand on three legs and press its E-stop button with a fore foot.

The paper's intervention (§IV-C): the button is spring-loaded and latches once pushed in
``estop.latch`` (10 mm), which takes ``estop.stiffness · latch`` ≥ 15 N; its centre is
``estop.height`` above the floor. The robot walks ``estop.distance`` with the static walk,
stops, goes on three legs (``ManipulationMode``, with the robot's manipulator foot: the left
fore), and a scripted operator drives the foot through the simulated haptic device and the
bounded mapping. Its path to the front of the button passes through the fully stretched leg —
the knee's singular configuration — to the knee's other side (the image of a smooth joint path,
so the foot touches the edge of its reach with zero radial speed and leaves it); it presses the
button in until it latches, holds, backs off, and crosses back the same way before the foot is
put down and the robot stands again.
While a path crosses, the operator also gives the mode the knee's branch (``set_knee``). The
operator knows where the button is relative to the robot (as from the camera), not in the
world. The EKF is the state source throughout.

Metrics: ``button_pressed``, ``press_time_s`` (from engaging the device to the latch),
``max_button_travel_m``, ``max_foot_force_n`` (simulated contact force on the foot),
``force_est_err_rel`` (eq. 12 vs simulated, per sample, while the button is held in),
``knee_crossings`` (times the knee passed through the stretched leg), ``knee_stretch_err_min_rad``,
``leg_sigma_min_ratio`` (the leg Jacobian's smallest singular value over its value in the stand),
``crossing_torque_step_nm`` (largest one-tick torque change within 0.25 s of a crossing) against
``torque_step_limit_nm`` (a quarter of the smallest effort limit), ``crossing_foot_err_m`` (foot
to target there), ``max_torque_step_nm`` (whole manipulation), ``max_device_force_n`` vs
``device_limit_n``, ``back_to_stand``. Success: pressed; the singularity crossed (≥ 1 crossing,
an even number: the knee back on its own side) with torque steps within the limit and no QP
failure; device force within its limit; back to a stand.
"""

from __future__ import annotations

import math

import numpy as np

from pronghorn import _core
from pronghorn.estimation.contact_observer import MomentumObserver
from pronghorn.haptics import MappingParams, ScriptedDevice
from pronghorn.modes.teleop import TeleopLink
from pronghorn.planning.manipulation import (
    ManipulationMode,
    ManipulationParams,
    ManipulationRefused,
    height_refusal,
)
from pronghorn.scenarios.base import Context, min_jerk, quat_matrix
from pronghorn.scenarios.common import torque_steps
from pronghorn.scenarios.leg_ik import (
    LegFK,
    full_stretch,
    leg_ik,
    leg_sigma_ratio,
    other_knee_ik,
    press_stance,
)
from pronghorn.scenarios.tags import TAG_SIZE_M, Tag, facing, tag_plate
from pronghorn.scenarios.teleop import axes_mask, default_stand, feedback_metrics, force_errors
from pronghorn.scenarios.terrain import _box, estop_button
from pronghorn.scenarios.walk import Walk
from pronghorn.sim.world import flat_ground

RADIUS = 0.03  # foot sphere [m]
BUTTON_Y = 0.25  # the manipulator foot's lateral position in the default robot's stand [m]
FRONT_M = 0.05  # the operator's path stops this far in front of the button before the press [m]


class EStop(Walk):
    name = "estop"
    description = "walk to a panel, stand on three legs, press its E-stop button with the left fore foot"
    group = "estop"
    gait = "static_walk"

    def default_params(self):
        d = super().default_params()
        d["estop"].update(
            {
                "distance": 0.5,  # approach walk [m]
                "height": 0.40,  # button centre above the floor [m]
                # panel face ahead of the stopped base origin [m]: the button is 0.60 m from the
                # shifted hip, so pressing it in stretches the leg fully (the singularity)
                "standoff": 0.90,
                "fixed_standoff": False,  # the standoff at every height (else it follows the height)
                "latch": 0.010,  # the button latches pushed in this far [m]
                "travel": 0.030,  # ... and stops here (beyond the stretched leg's reach)
                "stiffness": 1600.0,  # [N/m]: 16 N at the latch
                "press_depth": 0.04,  # the operator aims this far beyond the button face [m]
                "device_limit_n": 12.0,
                "force_scale": 0.2,
                # the force fed back: "observer" (the momentum observer's) or "eq12" (the paper's)
                "feedback": "observer",
                "contact_force_max_n": 30.0,  # the force-limited press's push [N]
                "axes": "xyz",
                "settle_s": 0.8,
                # the mapping's reach bound, this far inside the stretched leg [m] (the crossing
                # path touches the stretched leg, so 0), and the band inside it where outward
                # motion slows down (narrow: the path's own radial speed is 0 there)
                "reach_margin": 0.0,
                "reach_band": 0.003,
                # each crossing path [s] (at 3.0 the knee bounced back off the stretched leg at
                # 0.45 and 0.50 m on seeds 0-4; at 4.5 it crossed out and back at every height)
                "cross_s": 4.5,
                # the operator holds the press this long [s] (the force-limited press settles
                # the push at contact_force_max_n meanwhile)
                "hold_s": 3.0,
            }
        )
        return d

    # ---------------------------------------------------------------- scene
    def _panel_x(self, params) -> float:
        return float(self._p(params, "distance") + self._standoff(params))

    def _button_face(self, params) -> np.ndarray:
        """The centre of the button's face (world) [m]."""
        return np.array([self._panel_x(params) - 0.02, BUTTON_Y, float(self._p(params, "height"))])

    def _standoff(self, params) -> float:
        """The panel face ahead of the stopped base [m].

        ``estop.standoff`` at 0.40 m; at another height the face moves so that the button stays
        as far from the stand's hip (the pressing leg just stretches at the latch, as at 0.40 m);
        ``estop.fixed_standoff`` keeps it.
        """
        standoff = float(self._p(params, "standoff"))
        if self._p(params, "fixed_standoff"):
            return standoff
        hip = default_stand(ManipulationParams().lower_m)[1]  # the hip on three legs
        dy = BUTTON_Y - hip[1]

        def dx(h):
            return math.sqrt(max(reach2 - dy**2 - (hip[2] - h) ** 2, 0.0))

        reach2 = (standoff - hip[0]) ** 2 + dy**2 + (hip[2] - 0.40) ** 2
        return standoff + dx(float(self._p(params, "height"))) - dx(0.40)

    def scene(self, params):
        friction = params["sim.friction"]
        x_face, h = self._panel_x(params), float(self._p(params, "height"))
        k, travel = float(self._p(params, "stiffness")), float(self._p(params, "travel"))
        if not (0.0 < h <= 2.0):  # the robot's own reach is checked at setup (``_check_reach``)
            raise ValueError(f"estop.height must be in (0, 2] m, got {h}")
        if not (0.0 < self._p(params, "latch") < travel):
            raise ValueError("estop.latch must be in (0, estop.travel)")

        def build(spec):
            flat_ground(spec, friction)
            _box(
                spec, "panel", (x_face + 0.05, 0.1, 0.5), (0.05, 0.5, 0.5), friction, rgba=(0.75, 0.7, 0.2, 1)
            )
            estop_button(spec, (x_face, BUTTON_Y, h), friction, stiffness=k, travel=travel)
            # the panel's tag (as the course's), in front of the robot's line; visual only
            face = self._button_face(params)
            centre = np.array([x_face - 0.0005, BUTTON_Y - 0.25, 0.555])
            tag_plate(
                spec, Tag("estop_button", 0, TAG_SIZE_M, centre, facing(np.array([-1.0, 0.0, 0.0])), face)
            )

        return [build]

    def duration(self, params):
        walk = super().duration(params)
        p = ManipulationParams()
        hold, cross = float(self._p(params, "hold_s")), float(self._p(params, "cross_s"))
        return (
            walk
            + p.shift_s * 2
            + 2 * p.settle_s
            + 2 * p.unload_s
            + p.lift_s
            + p.place_s
            + 2.5
            + 8.5
            + 2 * cross
            + hold
        )

    # ---------------------------------------------------------------- setup
    def setup(self, ctx: Context) -> None:
        super().setup(ctx)
        p = ctx.params
        sim = ctx.sim
        robot = ctx.robot
        self._button_q = sim.model.jnt_qposadr[sim.model.joint("estop_button").id]
        mask = axes_mask(self._p(p, "axes"))
        self.mode = ManipulationMode(
            robot, ctx.ctrl, ctx.kin, self.planner.tasks, params=ManipulationParams(mask=mask)
        )
        foot = self.mode.foot
        too_high = height_refusal(robot, ctx.kin, self.q0, foot, self._p(p, "height"))
        if too_high:
            raise ValueError(f"estop.height: {too_high}")
        leg = [sim.model.jnt_qposadr[sim.model.joint(name).id] for name in robot.legs[foot]]
        self._button_leg_qpos = np.array([self._button_q, *leg])
        ctx.tasks[f"{foot}_shank"] = self.mode.task
        self._sim_t = 0.0
        self.device = ScriptedDevice(self._script, lambda: self._sim_t, float(self._p(p, "device_limit_n")))
        self._fk = LegFK(robot, foot)
        self._kfe_straight, reach = full_stretch(self._fk, robot.q_stand[robot.leg_joints(foot)])
        self._stance_offset, self._stance_note = self._press_stance(ctx)
        dx, dy, dz = self._stance_offset
        ahead = float(self._p(p, "distance")) + dx
        self._target = float(math.hypot(ahead, dy))  # the walk (Walk.command) goes there
        if self._target > 1e-9:  # (no walk: no heading)
            self._heading = (ahead / self._target, dy / self._target)
        self.mode.params.lower_m -= dz
        self.link = TeleopLink(
            self.device,
            MappingParams(
                force_scale=float(self._p(p, "force_scale")),
                # just inside the fully stretched leg: the out-reach takes the leg to its
                # singular configuration (measured: with the bound 1 cm beyond it, the top-priority
                # foot task dragged the base along the leg axis, the knee flipped and the robot fell)
                reach_max_m=reach - float(self._p(p, "reach_margin")),
                reach_band_m=float(self._p(p, "reach_band")),
                box_lo_m=(-0.30, -0.30, -0.60),
                box_hi_m=(0.70, 0.50, 0.50),
                contact_force_max_n=float(self._p(p, "contact_force_max_n")),
            ),
            foot=foot,
            hip=robot.hip_frame(foot),
            observer=MomentumObserver(robot) if self._feedback(p) == "observer" else None,
            legs=robot.foot_names,
        )
        self._manipulating = False
        self._t_ready = None
        self._stopped = False
        self.refusal = ""
        self._waypoints = None

    def _press_stance(self, ctx: Context) -> tuple[np.ndarray, str]:
        """How the stance moves for this button: the stop ``(dx, dy)`` off ``distance``, the base ``dz`` up.

        From the leg's IK and joint limits (``leg_ik.press_stance``) at the three-legged stance the
        mode will take there (``ManipulationMode.support_base``), so that the press is inside the
        leg's joint range: at 0.50 m the default stance left the button's centre 0.3 rad of
        abduction beyond the limit, and the foot pressed the cap's rim. The operator's path is
        planned from where the robot then sees the button. If no candidate does, the default
        stance and the reason.
        """
        p, robot, kin, foot = ctx.params, ctx.robot, ctx.kin, self.mode.foot
        q = self.q0.copy()
        R = quat_matrix(q[3:7])  # the start's heading (the leg's kinematics are in the base frame)
        q[0:2] += float(self._p(p, "distance")) * R[0:2, 0]
        q[2] = self.planner.params.base_height  # where the walk stands
        base = self.mode.support_base(q)  # leaves the kinematics at q
        hip = np.asarray(kin.frame_pose(robot.hip_frame(foot))[0]) + base - q[0:3]
        lifted = np.asarray(kin.frame_pose(foot)[0]) + np.array([0.0, 0.0, self.mode.params.lift_m])
        k = robot.leg_joints(foot)
        # the operator's front point (``_plan_operator``), 5 cm before the sphere touches the face
        front = self._button_face(p) - np.array([RADIUS + FRONT_M, 0.0, 0.0])
        lo, hi = robot.position_limit
        try:
            j_lift = leg_ik(self._fk, R.T @ (lifted - hip), robot.q_stand[k])
            to_front, limits = R.T @ (front - hip), (lo[k], hi[k])
            offset, _ = press_stance(self._fk, np.zeros(3), to_front, j_lift, self._kfe_straight, limits)
            note = ""
        except RuntimeError as none:
            offset, note = np.zeros(3), str(none)
        kin.compute(self.q0, np.zeros(robot.nq - 1))
        return offset, note

    def _feedback(self, params) -> str:
        source = str(self._p(params, "feedback"))
        if source not in ("observer", "eq12"):
            raise ValueError(f"estop.feedback must be 'observer' or 'eq12', got '{source}'")
        return source

    # ---------------------------------------------------------------- operator
    def _plan_operator(self, ctx: Context, t: float, q: np.ndarray) -> None:
        """The scripted operator's path (world, estimated frame), from where it sees the button.

        Out: from the lifted foot to 5 cm in front of the button along the image of a smooth
        joint path whose knee passes through the fully stretched leg (the foot touches the
        boundary of its reach with zero radial speed and leaves it again: the knee's singular
        configuration, crossed to the knee's other side). In until the button latches, hold,
        out. Back: the same kind of path, the knee crossing back, to the lifted foot.
        """
        p = ctx.params
        R_est = quat_matrix(q[3:7])
        q_true, _ = ctx.sim.state()
        R_true = quat_matrix(q_true[3:7])
        button_W = self._button_face(p)
        button = q[0:3] + R_est @ (R_true.T @ (button_W - q_true[0:3]))  # seen from the robot
        touch = button - R_est @ np.array([RADIUS, 0.0, 0.0])  # sphere centre touching it
        start = self.mode.target_p.copy()
        front = touch - R_est @ np.array([FRONT_M, 0.0, 0.0])
        press = touch + R_est @ np.array([float(self._p(p, "press_depth")), 0.0, 0.0])
        foot = self.mode.foot
        hip = np.asarray(ctx.kin.frame_pose(ctx.robot.hip_frame(foot))[0])
        j_lift = leg_ik(self._fk, R_est.T @ (start - hip), q[7 + np.array(ctx.robot.leg_joints(foot))])
        j_front = other_knee_ik(self._fk, R_est.T @ (front - hip), j_lift, self._kfe_straight)
        cross = float(self._p(p, "cross_s"))
        self._segments = [
            (0.3, ("hold", start)),
            (cross, ("joint", j_lift, j_front)),
            (0.3, ("hold", front)),
            (1.5, ("line", front, press)),
            (float(self._p(p, "hold_s")), ("hold", press)),
            (1.2, ("line", press, front)),
            (0.3, ("hold", front)),
            (cross, ("joint", j_front, j_lift)),
            (0.3, ("hold", start)),
        ]
        self._hip0, self._R_anchor, self._anchor, self._t_plan = hip, R_est, start, t
        self._waypoints = True

    def _path(self, seg, s: float, duration: float) -> np.ndarray:
        kind = seg[0]
        if kind == "hold":
            return seg[1]
        a, _, _ = min_jerk(s, 0.0, duration)
        if kind == "line":
            return seg[1] + a * (seg[2] - seg[1])
        j = seg[1] + a * (seg[2] - seg[1])
        return self._hip0 + self._R_anchor @ self._fk(j)

    def _knee_reference(self, t: float) -> tuple[float, float, float] | None:
        """The operator's knee (angle, rate, acceleration) along a joint segment, else None."""
        s = t - self._t_plan
        for duration, seg in self._segments:
            if 0.0 <= s <= duration:
                if seg[0] != "joint":
                    return None
                a, da, dda = min_jerk(s, 0.0, duration)
                k0, k1 = seg[1][2], seg[2][2]
                return k0 + a * (k1 - k0), da * (k1 - k0), dda * (k1 - k0)
            s -= duration
        return None

    def _script(self, t: float):
        if self._waypoints is None:
            return np.zeros(3), None, False
        s = t - self._t_plan
        for duration, seg in self._segments:
            if s <= duration:
                x = self._path(seg, s, duration)
                return self._R_anchor.T @ (x - self._anchor), None, True
            s -= duration
        x = self._path(self._segments[-1][1], 0.0, 1.0)
        return self._R_anchor.T @ (x - self._anchor), None, False  # done: release

    def _operator_done(self, t: float) -> bool:
        return self._waypoints is not None and t - self._t_plan > sum(d for d, _ in self._segments) + 0.2

    # ---------------------------------------------------------------- tick
    def estimator_contacts(self) -> list[bool]:
        return self.mode.estimator_contacts() if self._manipulating else self.planner.estimator_contacts()

    def update(self, ctx: Context, t, q, v) -> None:
        if not self._manipulating:
            super().update(ctx, t, q, v)
            stood = self._phase == "done" and self.planner.sched.gait.name == "stand"
            if stood and all(self.planner.stance.values()):
                self._t_ready = t if self._t_ready is None else self._t_ready
                if t - self._t_ready >= self._p(ctx.params, "settle_s"):
                    try:
                        self.mode.start(t, q, v, list(self.mode.legs))
                        self._manipulating = True
                    except ManipulationRefused as refused:  # retried; the reason is reported
                        self.refusal = str(refused)
            return
        mode = self.mode
        mode.update(t, self._dt, q, v)
        if mode.state == "manipulate":
            if self._waypoints is None:
                self._plan_operator(ctx, t, q)
            self._sim_t = t
            self.link.step(ctx.kin, mode, t, q, self._dt, v=v, frame=ctx.frame)
            knee = self._knee_reference(t)
            if knee is not None:  # the operator's path crosses the stretched leg: the knee's branch
                mode.set_knee(*knee)
            else:
                mode.release_knee()
            if self._operator_done(t) and not self._stopped:
                mode.stop()
                self._stopped = True
                self.link.release()

    def observe(self, ctx: Context, t) -> None:
        super().observe(ctx, t)
        # raw per tick, in one record (finish derives the series): the button's and the foot's leg's
        # true joints, and what only the robot side knows this tick (the mode, its force
        # estimate, the device's force, the foot task's error, the engagement time)
        mode, link = self.mode, self.link
        ctx.record(
            "estop_raw",
            (
                mode.state if self._manipulating else "walk",
                ctx.sim.data.qpos[self._button_leg_qpos],  # the button, the leg's joints (base first)
                mode.force_estimate(),
                link.force.copy(),  # fed back (the observer's, or eq. 12)
                link.saturated,
                self.device.forces[-1][1] if self.device.forces else _ZERO3,
                ctx.ctrl.task_error(mode.task) if mode.lifted else None,
                link.t_engaged if link.t_engaged is not None else np.nan,
            ),
        )

    def finish(self, ctx: Context) -> None:
        super().finish(ctx)
        log = ctx.log
        raw = log.get("estop_raw", [])
        if not raw:
            return
        state, q, f_est, f_fed, saturated, f_dev, errs, engaged = zip(*raw, strict=True)
        q = np.array(q)
        log["state"], log["button"], log["leg_joints"] = np.array(state), q[:, 0], q[:, 1:4]
        log["f_est"], log["f_dev"], log["engaged_t"] = np.array(f_est), np.array(f_dev), np.array(engaged)
        log["f_fed"], log["saturated"] = np.array(f_fed), np.array(saturated)
        log["f_sim"] = ctx.sim.decode_truth_forces(log["truth_rows"], [self.mode.foot])[:, 0]
        log["tau_step"] = torque_steps(ctx.series("tau"))  # the controller's torques (the runner's series)
        foot_err = np.zeros(len(errs))
        lifted = [i for i, e in enumerate(errs) if e is not None]
        if lifted:
            foot_err[lifted] = np.linalg.norm(np.array([errs[i] for i in lifted])[:, 0:3], axis=1)
        log["foot_err"] = foot_err

    def evaluate(self, ctx: Context):
        p = ctx.params
        t = ctx.series("time")
        button = ctx.series("button")
        latch = float(self._p(p, "latch"))
        pressed = button >= latch
        state = ctx.series("state")
        manip = np.isin(state, ["lift", "manipulate", "place"])
        f_sim, f_est = ctx.series("f_sim"), ctx.series("f_est")
        t_engaged = self.link.t_engaged
        press_time = float(t[np.argmax(pressed)] - t_engaged) if pressed.any() and t_engaged else float("inf")
        # steady press: the button held in at its stop, the foot still
        held = (button >= latch) & (np.linalg.norm(f_sim, axis=1) > 5.0)
        rel, rel_mean = force_errors(f_sim[held], f_est[held])
        kfe = ctx.series("leg_joints")[:, 2]
        dev = kfe[manip] - self._kfe_straight if manip.any() else np.array([np.inf])
        side = np.sign(dev)
        cross = np.flatnonzero(side[1:] != side[:-1]) if manip.any() else np.array([], dtype=int)
        t_cross = t[manip][cross] if manip.any() else np.array([])
        self._crossings = [float(x) for x in t_cross]  # for the plots
        near = np.zeros(len(t), dtype=bool)
        for tc in t_cross:
            near |= np.abs(t - tc) <= 0.25
        foot_err = ctx.series("foot_err")
        joints = ctx.series("leg_joints")[manip][::4]
        sigma = leg_sigma_ratio(ctx.robot, ctx.kin, self.mode.foot, joints) if manip.any() else np.ones(1)
        steps = ctx.series("tau_step")
        f_dev = np.linalg.norm(ctx.series("f_dev"), axis=1)
        metrics = {
            "button_pressed": bool(pressed.any()),
            "press_time_s": press_time,
            "max_button_travel_m": float(button.max()),
            "max_foot_force_n": float(np.linalg.norm(f_sim[manip], axis=1).max()) if manip.any() else 0.0,
            "force_est_err_rel": rel,
            "force_est_mean_err_rel": rel_mean,
            "press_held_s": float(held.sum() / ctx.control_rate),
            "knee_stretch_err_min_rad": float(np.abs(dev).min()),
            # σ_min of the leg's 3 × 3 Jacobian relative to the stand's: 0 at full stretch
            "leg_sigma_min_ratio": float(sigma.min()),
            "knee_crossings": int(len(t_cross)),
            "knee_crossing_times_s": [float(x) for x in t_cross],
            "crossing_torque_step_nm": float(steps[near].max()) if near.any() else 0.0,
            "torque_step_limit_nm": float(0.25 * np.min(ctx.robot.effort_limit)),
            "manipulation_qp_failures": _qp_failures(ctx, t[manip]) if manip.any() else 0,
            "crossing_foot_err_m": float(foot_err[near].max()) if near.any() else 0.0,
            "max_device_force_n": float(f_dev.max()) if len(f_dev) else 0.0,
            "device_limit_n": float(self.device.max_force_n),
            "max_torque_step_nm": float(steps[manip].max()) if manip.any() else 0.0,
            "back_to_stand": bool(state[-1] == "stand" and self._stopped),
            "approach_m": float(ctx.series("base_pos")[-1, 0] - ctx.series("base_pos")[0, 0]),
            "refusal": self.refusal,
            # the stance moved for the press [m] (``_press_stance``): the stop ahead and sideways,
            # the base up on three legs; and why not, if no stance did
            **{f"press_stance_{k}_m": float(x) for k, x in zip("xyz", self._stance_offset, strict=True)},
            "press_stance_note": self._stance_note,
            **feedback_metrics(ctx, f_sim, state == "manipulate", self.link.params, self.device.max_force_n),
        }
        ok = (
            metrics["button_pressed"]
            and metrics["knee_crossings"] >= 1
            and metrics["knee_crossings"] % 2 == 0
            and metrics["crossing_torque_step_nm"] <= metrics["torque_step_limit_nm"]
            and metrics["manipulation_qp_failures"] == 0
            and metrics["max_device_force_n"] <= metrics["device_limit_n"]
            and metrics["back_to_stand"]
        )
        return metrics, bool(ok)

    def plots(self, ctx: Context, out_dir: str):
        from pronghorn.scenarios.estop_plots import estop_plots

        return estop_plots(self, ctx, out_dir)


def _qp_failures(ctx: Context, window: np.ndarray) -> int:
    """Ticks whose QP failed between the first and last time of ``window``."""
    t, status = ctx.series("t"), ctx.series("status")
    inside = (t >= window[0]) & (t <= window[-1])
    return int(np.sum(status[inside] == int(_core.Status.QP_FAILED.value)))


_ZERO3 = np.zeros(3)  # the device force before its first sample (never written to)
