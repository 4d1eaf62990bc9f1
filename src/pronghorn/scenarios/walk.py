"""``walk``: static walk on flat ground at a commanded velocity (issue 3, in progress).

The locomotion planner drives the controller from the gait schedule. The legged EKF,
fed by the simulated IMU and encoders, is the state source of the controller and the
planner (``walk.estimator_in_loop``, default true); the true state is used only for
the metrics.
"""

from __future__ import annotations

import numpy as np

from pronghorn.estimation.ekf import LeggedEkf
from pronghorn.planning.footstep import VelocityLimits
from pronghorn.planning.gait import GAITS
from pronghorn.planning.locomotion import LocomotionPlanner
from pronghorn.scenarios.base import Context, Scenario
from pronghorn.scenarios.common import rot_error, standing_state
from pronghorn.scenarios.plotting import plot_series
from pronghorn.sim.sensors import SensorSuite

LEGS = ("LF", "LH", "RF", "RH")


class Walk(Scenario):
    name = "walk"
    description = "static walk on flat ground at a commanded velocity (walk.distance at walk.speed)"
    group = "walk"
    gait = "static_walk"

    def default_params(self):
        return {
            self.group: {
                "speed": 0.15,
                "distance": 3.0,
                "ramp_s": 0.0,
                "turn_deg": 0.0,
                "turn_rate": 0.5,
                "period": 2.4,
                "duty": 0.9,
                "step_height": 0.06,
                "start_s": 1.0,
                "estimator_in_loop": True,
            }
        }

    def _p(self, params, key):
        return params[f"{self.group}.{key}"]

    def _schedule(self, params):
        """(start, end of translation, start of turn, end of turn) [s]; ramps up and down."""
        start = self._p(params, "start_s")
        move = self._p(params, "distance") / self._p(params, "speed") + self._p(params, "ramp_s")
        turn = np.deg2rad(abs(self._p(params, "turn_deg"))) / self._p(params, "turn_rate")
        return start, start + move, start + move + 1.0, start + move + 1.0 + turn

    def duration(self, params):
        return self._schedule(params)[3] + 1.0

    def initial_state(self, ctx: Context):
        self.q0, v0 = standing_state(ctx)
        return self.q0, v0

    def setup(self, ctx: Context) -> None:
        p = ctx.params
        gait = GAITS[self.gait](
            period=self._p(p, "period"), duty=self._p(p, "duty"), step_height=self._p(p, "step_height")
        )
        self.planner = LocomotionPlanner(ctx.robot, ctx.ctrl, ctx.kin, self.q0, gait)
        self.planner.limits = VelocityLimits(vx=1.0, vy=0.3, wz=1.0)
        ctx.tasks.update({k: v for k, v in self.planner.tasks.items()})
        ctx.contacts = list(LEGS)
        self.sensors = SensorSuite(ctx.sim, seed=int(np.random.randint(0, 2**31 - 1)))
        self.ekf = LeggedEkf(ctx.robot)
        self.ekf.reset(*ctx.sim.state())
        self._dt = 1.0 / ctx.control_rate
        self._stopping = False

    def command(self, params, t) -> tuple[float, float, float]:
        """Velocity command (v_x, v_y, ω_z) at time t: ramp, cruise, stop, turn in place."""
        start, stop, turn0, turn1 = self._schedule(params)
        speed, ramp = self._p(params, "speed"), self._p(params, "ramp_s")
        if start <= t < stop:
            scale = min(1.0, (t - start) / ramp, (stop - t) / ramp) if ramp > 0 else 1.0
            return speed * scale, 0.0, 0.0
        if turn0 <= t < turn1:
            return 0.0, 0.0, float(np.sign(self._p(params, "turn_deg"))) * self._p(params, "turn_rate")
        return 0.0, 0.0, 0.0

    def state_source(self, ctx: Context):
        """The EKF on simulated IMU and encoders, when ``walk.estimator_in_loop``."""
        return _EstimatedState(self, ctx) if self._p(ctx.params, "estimator_in_loop") else None

    def update(self, ctx: Context, t, q, v) -> None:
        p = ctx.params
        start, stop, _, _ = self._schedule(p)
        self.planner.set_command(*self.command(p, t))
        _, _, _, turn1 = self._schedule(p)
        done = turn1 if self._p(p, "turn_deg") != 0.0 else stop
        if t >= done and not self._stopping:  # motion over: back to a stand (at all feet down)
            self.planner.request_gait(GAITS["stand"]())
            self._stopping = True
        self.planner.update(t, 1.0 / ctx.control_rate, q, v)
        ctx.contacts = [leg for leg in LEGS if self.planner.stance[leg]]
        self._moving = start + self._p(p, "ramp_s") <= t < stop - self._p(p, "ramp_s")

    def observe(self, ctx: Context, t) -> None:
        sim = ctx.sim
        if not self._p(ctx.params, "estimator_in_loop"):
            self.estimate()
        q, v = sim.state()
        ctx.record("time", t)
        ctx.record("base_pos", q[0:3].copy())
        ctx.record("base_vel_W", sim.base_rotation() @ v[0:3])
        ctx.record("moving", self._moving)
        ctx.record("est_pos", self.ekf.p_W.copy())
        ctx.record("est_rot_err", rot_error(self.ekf.R_WB, sim.base_rotation()))
        ctx.record("feet", np.array([sim.site_position(leg) for leg in LEGS]))
        R = sim.base_rotation()
        ctx.record("yaw", float(np.arctan2(R[1, 0], R[0, 0])))
        ctx.record("stance", np.array([self.planner.stance[leg] for leg in LEGS]))

    def evaluate(self, ctx: Context):
        p = ctx.params
        pos = ctx.series("base_pos")
        vel = ctx.series("base_vel_W")
        moving = ctx.series("moving").astype(bool)
        feet, stance = ctx.series("feet"), ctx.series("stance")
        # stance slip: horizontal motion of each foot while it stays in stance
        slip = 0.0
        for k in range(4):
            start = None
            for i in range(len(stance)):
                if stance[i, k] and start is None:
                    start = feet[i, k, :2]
                elif stance[i, k]:
                    slip = max(slip, float(np.linalg.norm(feet[i, k, :2] - start)))
                else:
                    start = None
        est_err = ctx.series("est_pos") - pos
        rot = ctx.series("est_rot_err")
        vel_err = vel[moving, 0] - self._p(p, "speed") if moving.any() else np.zeros(1)
        t = ctx.series("time")
        turn0 = self._schedule(p)[2]
        before_turn = t < turn0
        turn = np.deg2rad(self._p(p, "turn_deg"))
        yaw = np.unwrap(ctx.series("yaw"))
        metrics = {
            "distance_m": float(pos[before_turn][-1, 0] - pos[0, 0]) if before_turn.any() else 0.0,
            "vel_err_rms_mps": float(np.sqrt(np.mean(vel_err**2))),
            "max_stance_slip_m": slip,
            "est_pos_drift_m": float(np.linalg.norm(est_err[-1])),
            "est_rot_err_max_rad": float(np.abs(rot[:, 0:2]).max()),
            "est_yaw_drift_rad": float(abs(rot[-1, 2])),
            "estimator_in_loop": bool(self._p(p, "estimator_in_loop")),
        }
        ok = metrics["distance_m"] >= self._p(p, "distance") - 0.05
        if turn != 0.0:
            metrics["yaw_err_rad"] = float(yaw[-1] - yaw[0] - turn)
            ok = ok and abs(metrics["yaw_err_rad"]) <= np.deg2rad(5.0)
        return metrics, bool(ok)

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """One EKF step on fresh sensor readings; returns the estimated (q, v)."""
        reading = self.sensors.read()
        self.ekf.step(reading, [self.planner.stance[leg] for leg in LEGS], self._dt)
        return self.ekf.state()

    def plots(self, ctx: Context, out_dir: str):
        t = ctx.series("time")
        return [
            plot_series(
                out_dir,
                "walk_base_position",
                t,
                ctx.series("base_pos"),
                ["x", "y", "z"],
                "position [m]",
                "walk: true base position",
            ),
            plot_series(
                out_dir,
                "walk_estimator_error",
                t,
                (ctx.series("est_pos") - ctx.series("base_pos")) * 1000,
                ["x", "y", "z"],
                "error [mm]",
                "walk: EKF base position error",
            ),
        ]


class _EstimatedState:
    """State source: the walk's EKF, stepped once per control tick."""

    def __init__(self, scenario: Walk, ctx: Context) -> None:
        self.scenario = scenario

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        return self.scenario.estimate()


class Trot(Walk):
    name = "trot"
    description = "trot at a commanded velocity (trot.distance at trot.speed), then turn 90° in place"
    group = "trot"
    gait = "trot"

    def default_params(self):
        d = super().default_params()
        d["trot"].update(
            {
                "speed": 0.5,
                "distance": 5.0,
                "ramp_s": 1.0,
                "turn_deg": 90.0,
                "turn_rate": 0.5,
                "period": 0.5,
                "duty": 0.55,
                "step_height": 0.08,
            }
        )
        return d
