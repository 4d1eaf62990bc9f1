"""``estop``: walk up to a panel, stand on three legs and press its E-stop button with the LF foot.

The paper's intervention (§IV-C): the button is spring-loaded and latches once pushed in
``estop.latch`` (10 mm), which takes ``estop.stiffness · latch`` ≥ 15 N; its centre is
``estop.height`` above the floor. The robot walks ``estop.distance`` with the static walk,
stops, goes on three legs (``ManipulationMode``), and a scripted operator drives the foot
through the simulated haptic device and the bounded mapping: out to the leg's full stretch (the
knee's singular configuration), to the front of the button, in until it latches, and back; the
foot is put down and the robot stands again. The operator knows where the button is relative to
the robot (as from the camera), not in the world. The EKF is the state source throughout.

Metrics: ``button_pressed``, ``press_time_s`` (from engaging the device to the latch),
``max_button_travel_m``, ``max_foot_force_n`` (simulated contact force on the foot),
``force_est_err_rel`` (eq. 12 vs simulated, per sample, while the button is held in),
``knee_stretch_err_min_rad`` (closest approach of the knee to the fully stretched leg),
``leg_sigma_min_ratio`` (the leg Jacobian's smallest singular value over its value in the stand)
and ``singular_region_reached`` (≤ 10 %), ``knee_flipped``, ``max_device_force_n`` vs
``device_limit_n``, ``back_to_stand``. Success: pressed, the near-singular leg reached and left on
the knee's own side with no fall, device force within its limit, back to a stand.
"""

from __future__ import annotations

import mujoco
import numpy as np

from pronghorn.haptics import MappingParams, ScriptedDevice
from pronghorn.model.mjcf import WORLD_CONAFFINITY, WORLD_CONTYPE
from pronghorn.planning.manipulation import LEGS, ManipulationMode, ManipulationParams, ManipulationRefused
from pronghorn.scenarios.base import Context, min_jerk, quat_matrix
from pronghorn.scenarios.teleop import FOOT, TeleopLink, axes_mask, force_errors, force_plots
from pronghorn.scenarios.terrain import _box
from pronghorn.scenarios.walk import Walk
from pronghorn.sim.world import flat_ground

RADIUS = 0.03  # foot sphere [m]
BUTTON_Y = 0.25  # the LF foot's lateral position in the stand [m]


class EStop(Walk):
    name = "estop"
    description = "walk to a panel, stand on three legs, press its E-stop button with the LF foot"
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
                "latch": 0.010,  # the button latches pushed in this far [m]
                "travel": 0.030,  # ... and stops here (beyond the stretched leg's reach)
                "stiffness": 1600.0,  # [N/m]: 16 N at the latch
                "press_depth": 0.04,  # the operator aims this far beyond the button face [m]
                "device_limit_n": 12.0,
                "force_scale": 0.2,
                "axes": "xyz",
                "settle_s": 0.8,
                # the mapping's reach bound, this far inside the stretched leg [m]: the knee comes
                # within 0.05-0.1 rad of straight and back, on its own side (at 0 the knee crossed and
                # its torque chattered at the effort limit; 1 cm beyond, the robot fell)
                "reach_margin": 0.0005,
            }
        )
        return d

    # ---------------------------------------------------------------- scene
    def _panel_x(self, params) -> float:
        return float(self._p(params, "distance") + self._p(params, "standoff"))

    def scene(self, params):
        friction = params["sim.friction"]
        x_face, h = self._panel_x(params), float(self._p(params, "height"))
        k, travel = float(self._p(params, "stiffness")), float(self._p(params, "travel"))
        if not (0.2 <= h <= 0.6):
            raise ValueError(f"estop.height must be in [0.2, 0.6] m, got {h}")
        if not (0.0 < self._p(params, "latch") < travel):
            raise ValueError("estop.latch must be in (0, estop.travel)")

        def build(spec):
            flat_ground(spec, friction)
            _box(
                spec, "panel", (x_face + 0.05, 0.1, 0.5), (0.05, 0.5, 0.5), friction, rgba=(0.75, 0.7, 0.2, 1)
            )
            body = spec.worldbody.add_body(
                name="estop_button", pos=[x_face, BUTTON_Y, h], mass=0.05, inertia=[2e-5, 2e-5, 2e-5]
            )
            body.explicitinertial = True
            body.ipos = [0.0, 0.0, 0.0]  # (add_body copies pos into the centre of mass offset)
            body.add_joint(
                name="estop_button",
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=[1.0, 0.0, 0.0],  # pushed into the panel
                stiffness=k,
                damping=3.0,
                range=[0.0, travel],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            )
            body.add_geom(  # 2 cm proud of the panel face, 4 cm radius; touches only the robot
                name="estop_button",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[0.04, 0.01, 0.0],
                pos=[-0.01, 0.0, 0.0],
                quat=[np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0],
                contype=WORLD_CONTYPE,
                conaffinity=WORLD_CONAFFINITY,
                friction=[friction, 0.005, 0.0001],
                rgba=[0.85, 0.1, 0.1, 1],
            )

        return [build]

    def duration(self, params):
        walk = super().duration(params)
        p = ManipulationParams()
        return walk + p.shift_s * 2 + 2 * p.settle_s + 2 * p.unload_s + p.lift_s + p.place_s + 2.5 + 16.0

    # ---------------------------------------------------------------- setup
    def setup(self, ctx: Context) -> None:
        super().setup(ctx)
        p = ctx.params
        sim = ctx.sim
        self._button_q = sim.model.jnt_qposadr[sim.model.joint("estop_button").id]
        self.mode = ManipulationMode(
            ctx.robot,
            ctx.ctrl,
            ctx.kin,
            self.planner.tasks,
            FOOT,
            ManipulationParams(mask=axes_mask(self._p(p, "axes"))),
        )
        ctx.tasks["LF_shank"] = self.mode.task
        self._sim_t = 0.0
        self.device = ScriptedDevice(self._script, lambda: self._sim_t, float(self._p(p, "device_limit_n")))
        stretch = _full_stretch(ctx)
        self._kfe_straight, reach = stretch
        self.link = TeleopLink(
            self.device,
            MappingParams(
                force_scale=float(self._p(p, "force_scale")),
                # just inside the fully stretched leg: the out-reach takes the leg to its
                # singular configuration (measured: with the bound 1 cm beyond it, the top-priority
                # foot task dragged the base along the leg axis, the knee flipped and the robot fell)
                reach_max_m=reach - float(self._p(p, "reach_margin")),
                box_lo_m=(-0.30, -0.30, -0.60),
                box_hi_m=(0.70, 0.50, 0.50),
            ),
        )
        self._kfe = ctx.robot.joint_names.index("LF_KFE")
        self._manipulating = False
        self._t_ready = None
        self._stopped = False
        self.refusal = ""
        self._waypoints = None
        self._last_tau = None

    # ---------------------------------------------------------------- operator
    def _plan_operator(self, ctx: Context, t: float, q: np.ndarray) -> None:
        """The scripted operator's path (world, estimated frame), from where it sees the button."""
        p = ctx.params
        R_est = quat_matrix(q[3:7])
        q_true, _ = ctx.sim.state()
        R_true = quat_matrix(q_true[3:7])
        button_W = np.array([self._panel_x(p) - 0.02, BUTTON_Y, self._p(p, "height")])  # its face
        button = q[0:3] + R_est @ (R_true.T @ (button_W - q_true[0:3]))  # seen from the robot
        touch = button - R_est @ np.array([RADIUS, 0.0, 0.0])  # sphere centre touching it
        start = self.mode.target_p.copy()
        front = touch - R_est @ np.array([0.05, 0.0, 0.0])
        press = touch + R_est @ np.array([float(self._p(p, "press_depth")), 0.0, 0.0])
        # out to the fully stretched leg, forward and down in front of the panel (the mapping holds
        # a target beyond the reach at the stretched leg: the knee's singular configuration), to
        # the front of the button, in until it latches, hold, out
        hip = np.asarray(ctx.kin.frame_pose("LF_THIGH")[0])
        out = R_est @ np.array([0.52, 0.15, -0.30])
        self._waypoints = [
            (0.3, start),
            (2.5, hip + 0.66 * out / np.linalg.norm(out)),
            (1.0, None),
            (2.5, front),
            (0.3, None),
            (1.5, press),
            (1.5, None),
            (1.2, front),
            (0.3, None),
        ]
        self._anchor, self._R_anchor, self._t_plan = start, R_est, t

    def _script(self, t: float):
        if self._waypoints is None:
            return np.zeros(3), None, False
        s = t - self._t_plan
        prev = self._waypoints[0][1]
        for duration, point in self._waypoints:
            point = prev if point is None else point
            if s <= duration:
                a, _, _ = min_jerk(s, 0.0, duration)
                x = prev + a * (point - prev)
                return self._R_anchor.T @ (x - self._anchor), None, True
            s -= duration
            prev = point
        return self._R_anchor.T @ (prev - self._anchor), None, False  # done: release

    def _operator_done(self, t: float) -> bool:
        return self._waypoints is not None and t - self._t_plan > sum(d for d, _ in self._waypoints) + 0.2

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
                        self.mode.start(t, q, v, list(LEGS))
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
            self.link.step(ctx, mode, t, q, self._dt)
            if self._operator_done(t) and not self._stopped:
                mode.stop()
                self._stopped = True
                self.link.release()

    def observe(self, ctx: Context, t) -> None:
        super().observe(ctx, t)
        sim = ctx.sim
        ctx.record("state", self.mode.state if self._manipulating else "walk")
        ctx.record("button", float(sim.data.qpos[self._button_q]))
        ctx.record("f_sim", sim.contact_force(FOOT))
        ctx.record("f_est", self.mode.force_estimate())
        ctx.record("f_dev", self.device.forces[-1][1] if self.device.forces else np.zeros(3))
        q_sim = sim.state()[0]
        ctx.record("lf_joints", q_sim[7 + self._kfe - 2 : 8 + self._kfe].copy())  # HAA, HFE, KFE
        tau = np.array(ctx.ctrl.tau)
        ctx.record("tau_step", 0.0 if self._last_tau is None else float(np.abs(tau - self._last_tau).max()))
        self._last_tau = tau
        ctx.record("engaged_t", self.link.t_engaged if self.link.t_engaged is not None else np.nan)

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
        kfe = ctx.series("lf_joints")[:, 2]
        dev = kfe[manip] - self._kfe_straight if manip.any() else np.array([np.inf])
        sigma = _leg_sigma_ratio(ctx, ctx.series("lf_joints")[manip][::4]) if manip.any() else np.array([1.0])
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
            "singular_region_reached": bool(sigma.min() <= 0.10),
            "knee_flipped": bool(np.any(np.sign(dev) != np.sign(dev[0]))),
            "max_device_force_n": float(f_dev.max()) if len(f_dev) else 0.0,
            "device_limit_n": float(self.device.max_force_n),
            "max_torque_step_nm": float(steps[manip].max()) if manip.any() else 0.0,
            "back_to_stand": bool(state[-1] == "stand" and self._stopped),
            "approach_m": float(ctx.series("base_pos")[-1, 0] - ctx.series("base_pos")[0, 0]),
            "refusal": self.refusal,
        }
        ok = (
            metrics["button_pressed"]
            and metrics["singular_region_reached"]
            and not metrics["knee_flipped"]
            and metrics["max_device_force_n"] <= metrics["device_limit_n"]
            and metrics["back_to_stand"]
        )
        return metrics, bool(ok)

    def plots(self, ctx: Context, out_dir: str):
        return force_plots(ctx, out_dir, self.name, self.device.max_force_n)


def _leg_sigma_ratio(ctx: Context, joints: np.ndarray) -> np.ndarray:
    """σ_min of the LF leg's foot Jacobian at each joint triple, over its value in the stand."""
    robot = ctx.robot
    k0 = robot.joint_names.index("LF_HAA")
    q = np.zeros(19)
    q[6], q[7:] = 1.0, robot.q_stand

    def sigma(j):
        q[7 + k0 : 10 + k0] = j
        ctx.kin.compute(q, np.zeros(18))
        J = np.asarray(ctx.kin.frame_jacobian(FOOT))[:3, 6 + k0 : 9 + k0]
        return float(np.linalg.svd(J, compute_uv=False)[-1])

    stand = sigma(robot.q_stand[k0 : k0 + 3])
    return np.array([sigma(j) for j in joints]) / stand


def _full_stretch(ctx: Context) -> tuple[float, float]:
    """(knee angle, hip-to-foot distance) of the fully stretched LF leg, from the model."""
    robot = ctx.robot
    k = robot.joint_names.index("LF_KFE")
    q = np.zeros(19)
    q[6], q[7:] = 1.0, robot.q_stand
    best = (0.0, 0.0)
    for kfe in np.linspace(-0.5, 0.7, 1201):
        q[7 + k] = kfe
        ctx.kin.compute(q, np.zeros(18))
        d = float(np.linalg.norm(np.asarray(ctx.kin.frame_pose(FOOT)[0]) - ctx.kin.frame_pose("LF_THIGH")[0]))
        if d > best[1]:
            best = (float(kfe), d)
    return best
