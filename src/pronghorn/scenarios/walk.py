"""``walk``: static walk on flat ground at a commanded velocity (issue 3, in progress).

The locomotion planner drives the controller from the gait schedule. The legged EKF,
fed by the simulated IMU and encoders, is the state source of the controller and the
planner (``walk.estimator_in_loop``, default true); the true state is used only for
the metrics.
"""

from __future__ import annotations

import numpy as np

from pronghorn.estimation.ekf import LeggedEkf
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

    def default_params(self):
        return {
            "walk": {
                "speed": 0.15,
                "distance": 3.0,
                "period": 2.4,
                "duty": 0.9,
                "step_height": 0.06,
                "start_s": 1.0,
                "estimator_in_loop": True,
            }
        }

    def duration(self, params):
        return params["walk.start_s"] + params["walk.distance"] / params["walk.speed"] + 1.0

    def initial_state(self, ctx: Context):
        self.q0, v0 = standing_state(ctx)
        return self.q0, v0

    def setup(self, ctx: Context) -> None:
        p = ctx.params
        gait = GAITS["static_walk"](
            period=p["walk.period"], duty=p["walk.duty"], step_height=p["walk.step_height"]
        )
        self.planner = LocomotionPlanner(ctx.robot, ctx.ctrl, ctx.kin, self.q0, gait)
        ctx.tasks.update({k: v for k, v in self.planner.tasks.items()})
        ctx.contacts = list(LEGS)
        self.sensors = SensorSuite(ctx.sim, seed=int(np.random.randint(0, 2**31 - 1)))
        self.ekf = LeggedEkf(ctx.robot)
        self.ekf.reset(*ctx.sim.state())
        self.walk_end = p["walk.start_s"] + p["walk.distance"] / p["walk.speed"]
        self._dt = 1.0 / ctx.control_rate

    def state_source(self, ctx: Context):
        """The EKF on simulated IMU and encoders, when ``walk.estimator_in_loop``."""
        return _EstimatedState(self, ctx) if ctx.params["walk.estimator_in_loop"] else None

    def update(self, ctx: Context, t, q, v) -> None:
        p = ctx.params
        moving = p["walk.start_s"] <= t < self.walk_end
        self.planner.set_command(p["walk.speed"] if moving else 0.0, 0.0, 0.0)
        self.planner.update(t, 1.0 / ctx.control_rate, q, v)
        ctx.contacts = [leg for leg in LEGS if self.planner.stance[leg]]
        self._moving = moving

    def observe(self, ctx: Context, t) -> None:
        sim = ctx.sim
        if not ctx.params["walk.estimator_in_loop"]:
            self.estimate()
        q, v = sim.state()
        ctx.record("time", t)
        ctx.record("base_pos", q[0:3].copy())
        ctx.record("base_vel_W", sim.base_rotation() @ v[0:3])
        ctx.record("moving", self._moving)
        ctx.record("est_pos", self.ekf.p_W.copy())
        ctx.record("est_rot_err", rot_error(self.ekf.R_WB, sim.base_rotation()))
        ctx.record("feet", np.array([sim.site_position(leg) for leg in LEGS]))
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
        vel_err = vel[moving, 0] - p["walk.speed"] if moving.any() else np.zeros(1)
        metrics = {
            "distance_m": float(pos[-1, 0] - pos[0, 0]),
            "vel_err_rms_mps": float(np.sqrt(np.mean(vel_err**2))),
            "max_stance_slip_m": slip,
            "est_pos_drift_m": float(np.linalg.norm(est_err[-1])),
            "est_rot_err_max_rad": float(np.abs(rot[:, 0:2]).max()),
            "est_yaw_drift_rad": float(abs(rot[-1, 2])),
            "estimator_in_loop": bool(p["walk.estimator_in_loop"]),
        }
        ok = metrics["distance_m"] >= p["walk.distance"] - 0.05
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
