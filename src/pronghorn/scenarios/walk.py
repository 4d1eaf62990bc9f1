"""``walk``: static walk on flat ground at a commanded velocity (issue 3, in progress).

The locomotion planner drives the controller from the gait schedule. The legged EKF,
fed by the simulated IMU and encoders, is the state source of the controller and the
planner (``walk.estimator_in_loop``, default true); the true state is used only for
the metrics.
"""

from __future__ import annotations

from itertools import chain

import numpy as np

from pronghorn.estimation.state import EkfEstimator, MocapEstimator
from pronghorn.geometry import wxyz_matrices
from pronghorn.model.scaling import Similarity
from pronghorn.planning.footstep import VelocityLimits
from pronghorn.planning.gait import GAITS
from pronghorn.planning.locomotion import LocomotionPlanner
from pronghorn.planning.tuning import GAIT_TUNING
from pronghorn.scenarios.base import Context, Scenario
from pronghorn.scenarios.common import base_gains, rotation_errors, stack_rows, standing_state


class EstimatedScenario(Scenario):
    """A scenario whose controller reads the legged EKF on the simulated sensors.

    ``start_estimator`` in ``setup``; subclasses say which feet the filter may trust
    (``estimator_contacts``).
    """

    def start_estimator(self, ctx: Context, in_loop: bool = True) -> None:
        """Seeded sensors and an EKF started at the robot's start pose (the odometry's origin).

        ``in_loop`` false: the controller acts on a motion-capture base state, and the EKF runs
        beside it for its metrics.
        """
        ctx.io.start_sensors(seed=int(np.random.randint(0, 2**31 - 1)), mocap=not in_loop)
        ekf = EkfEstimator(ctx.robot, ctx.control_rate)
        ctx.estimator = ekf if in_loop else MocapEstimator(shadow=ekf)
        ctx.estimator.reset(*ctx.sim.state())
        self.ekf = ekf.ekf
        self._ekf_estimator = ekf  # its last (q, v), kept by the loop's estimate stage
        self._dt = 1.0 / ctx.control_rate

    def estimator_contacts(self) -> list[bool]:
        """Stance flags of the EKF (the robot's feet, in role order)."""
        return [True] * 4


def _tuning(gait: str) -> dict:
    """The gait's tuned timing and swing gains (``planning.tuning``) as scenario parameters."""
    g = GAIT_TUNING[gait]
    keys = ("period", "duty", "step_height", "swing_kp", "swing_kd", "horizontal_end")
    return {k: getattr(g, k) for k in keys}


class Walk(EstimatedScenario):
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
                **_tuning(self.gait),
                "start_s": 1.0,
                "estimator_in_loop": True,
            }
        }

    similarity = Similarity()  # the reference robot's until ``initial_state`` knows the robot

    def _p(self, params, key):
        return params[f"{self.group}.{key}"]

    def target_distance(self, params) -> float:
        """Distance to walk before stopping (and turning) [m]."""
        return self._p(params, "distance")

    def _schedule(self, params):
        """(start, nominal walking time, turn time) [s]."""
        start = self._p(params, "start_s")
        for key in ("speed", "turn_rate"):  # divisors below (a 0 here was a ZeroDivisionError)
            if not self._p(params, key) > 0.0:
                raise ValueError(f"{self.group}.{key} must be > 0, got {self._p(params, key)}")
        move = self.target_distance(params) / self._p(params, "speed") + self._p(params, "ramp_s")
        turn = np.deg2rad(abs(self._p(params, "turn_deg"))) / self._p(params, "turn_rate")
        return start, move, turn

    def duration(self, params):
        # walking stops at the distance (as a "go 3 m" mission does), so waits for late feet
        # cost time, not distance: 100 % slack over the nominal walking time
        start, move, turn = self._schedule(params)
        return start + 2.0 * move + 1.0 + turn + 1.5

    def initial_state(self, ctx: Context):
        self.similarity = Similarity.of(ctx.robot)  # the robot's size, for the robot-sized geometry
        self.q0, v0 = standing_state(ctx)
        return self.q0, v0

    def setup(self, ctx: Context) -> None:
        p = ctx.params
        gait = GAITS[self.gait](
            period=self._p(p, "period"), duty=self._p(p, "duty"), step_height=self._p(p, "step_height")
        )
        self.planner = LocomotionPlanner(ctx.robot, ctx.ctrl, ctx.kin, self.q0, gait)
        self.planner.limits = VelocityLimits(vx=1.0, vy=0.3, wz=1.0)
        self._slope_of = (None, 0.0)  # (terrain plane, its slope): recomputed when the plane changes
        self._stance_was = None
        # the series observe appends to, and views of MuJoCo's buffers (they stay where they are):
        # the true base pose and velocity after the step, and the evaluation sensors
        d = ctx.sim.data
        views = (d.qpos[0:7], d.qvel[0:3], ctx.sim.truth_view())
        self._series = tuple(ctx.log.setdefault(k, []) for k in ("raw", "est_state", "flags")) + (views,)
        ctx.tasks.update({k: v for k, v in self.planner.tasks.items()})
        kp, kd = base_gains(ctx)  # the controller group's base gains (--set controller.base_kp=…)
        for name in ("base", "base_rot"):
            ctx.ctrl.set_task_gains(self.planner.tasks[name], kp, kd)
        # swing-foot gains and shape are the gait's (planning.tuning)
        kp, kd = np.full(6, float(self._p(p, "swing_kp"))), np.full(6, float(self._p(p, "swing_kd")))
        for leg in self.planner.legs:
            ctx.ctrl.set_task_gains(self.planner.tasks[leg], kp, kd)
        h_end = float(self._p(p, "horizontal_end"))
        if not 0.0 < h_end <= 1.0:
            raise ValueError(f"{self.group}.horizontal_end must be in (0, 1], got {h_end}")
        if not (self._p(p, "swing_kp") > 0 and self._p(p, "swing_kd") > 0):
            raise ValueError(f"{self.group}.swing_kp and swing_kd must be > 0")
        self.planner.params.horizontal_end = h_end
        ctx.contacts = list(self.planner.legs)
        self.start_estimator(ctx, in_loop=bool(self._p(p, "estimator_in_loop")))
        self._stopping = False
        # the command's schedule, read once (the tick runs at the control rate)
        self._times = self._schedule(p)
        self._target = self.target_distance(p)
        self._heading = (1.0, 0.0)  # the walk's direction in the base frame (a unit vector)
        self._phase, self._x0, self._t_stop, self._t_turn = "wait", np.zeros(2), np.inf, np.inf
        self._est_xy = self.q0[0:2].copy()
        self._speed, self._ramp = self._p(p, "speed"), self._p(p, "ramp_s")
        self._turning = self._p(p, "turn_deg") != 0.0
        self._turn_rate = float(np.sign(self._p(p, "turn_deg"))) * self._p(p, "turn_rate")
        self._t_update = 0.0

    def command(self, params, t) -> tuple[float, float, float]:
        """Velocity command (v_x, v_y, ω_z) at time t: start, walk the distance, settle, turn.

        The walked distance is the planner's (estimated) base travel since the start; the
        speed ramps up over ``ramp_s`` and down over the last ``speed · ramp_s / 2`` metres.
        """
        start, _, turn = self._times
        if self._phase == "wait" and t >= start:
            self._phase, self._x0 = "move", self._est_xy.copy()
        if self._phase == "move":
            remaining = self._target - float(np.linalg.norm(self._est_xy - self._x0))
            if remaining <= 0.0:
                self._phase, self._t_stop = "settle", t
            else:
                speed, ramp = self._speed, self._ramp
                scale = 1.0
                if ramp > 0:
                    scale = min(
                        1.0, max((t - start) / ramp, 0.05), max(remaining / (0.5 * speed * ramp), 0.2)
                    )
                return speed * scale * self._heading[0], speed * scale * self._heading[1], 0.0
        if self._phase == "settle" and t >= self._t_stop + 1.0:
            self._phase, self._t_turn = ("turn", t) if self._turning else ("done", t)
        if self._phase == "turn":
            if t < self._t_turn + turn:
                return 0.0, 0.0, self._turn_rate
            self._phase = "done"
        return 0.0, 0.0, 0.0

    def update(self, ctx: Context, t, q, v) -> None:
        self._est_xy = q[0:2]
        self.planner.set_command(*self.command(ctx.params, t))
        if self._phase == "done" and not self._stopping:  # back to a stand (at all feet down)
            self.planner.request_gait(GAITS["stand"]())
            self._stopping = True
        self.planner.update(t, self._dt, q, v)
        self._t_update = t

    def observe(self, ctx: Context, t) -> None:
        # bookkeeping for the metrics and the recorder, outside the timed control tick: one raw
        # row of truth, the estimate the loop already holds and a few flags (the fewer objects a
        # tick makes, the less it costs: 9 us alone, ~17 us between physics steps, measured),
        # from which ``finish`` derives the series after the run
        stance = self.planner.stance_flags
        if stance != self._stance_was:  # the contact set changes at lift-offs and touchdowns only
            self._stance_was = stance
            ctx.contacts = [leg for leg, down in zip(self.planner.legs, stance, strict=True) if down]
        # the command's speed along the walk's heading (straight ahead: exactly its v_x)
        cmd, (hx, hy) = self.planner.cmd, self._heading
        cruising = cmd[0] * hx + cmd[1] * hy >= self._speed
        self._moving = self._phase == "move" and self._t_update >= self._times[0] + self._ramp and cruising
        plane = self.planner.terrain.plane
        if plane is not self._slope_of[0]:  # the terrain estimate changes at touchdowns only
            self._slope_of = (plane, self.planner.terrain.slope_rad)
        raw, est, flags, views = self._series
        raw.append(np.concatenate(views + (self.planner.cmd,)))
        est.append(self._ekf_estimator.state())  # this tick's (q, v), a new pair each tick
        flags.append(
            (
                t,
                self._moving,
                self._phase in ("turn", "done"),
                self._slope_of[1],
                self.planner.grip.mu,
                *stance,
            )
        )

    def finish(self, ctx: Context) -> None:
        """The series the metrics and plots read, from the raw rows (vectorized, once)."""
        log = ctx.log
        rows, est = log.get("raw", []), log.get("est_state", [])
        if not rows:
            return
        raw = stack_rows(rows, -1)
        n_truth = raw.shape[1] - 13
        qpos, truth = raw[:, 0:7], raw[:, 10 : 10 + n_truth]
        log["truth_rows"] = truth  # the evaluation sensors (Simulator.decode_truth_*)
        flags = np.fromiter(chain.from_iterable(log["flags"]), float, count=9 * len(raw)).reshape(-1, 9)
        R = wxyz_matrices(qpos[:, 3:7])  # MuJoCo's (w x y z)
        log["time"], log["moving"], log["turning"] = flags[:, 0], flags[:, 1] > 0, flags[:, 2] > 0
        log["terrain_slope"], log["mu_est"], log["stance"] = flags[:, 3], flags[:, 4], flags[:, 5:9] > 0
        log["base_pos"], log["base_vel_W"], log["cmd"] = qpos[:, 0:3], raw[:, 7:10], raw[:, 10 + n_truth :]
        log["feet"], log["slide_vel"] = ctx.sim.decode_truth_contacts(truth, ctx.robot.foot_names)
        log["yaw"] = np.arctan2(R[:, 1, 0], R[:, 0, 0])
        log["tilt"] = np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0))
        qs, vs = zip(*est, strict=True)
        q_est = stack_rows(qs, -1)[:, 0:7]
        R_est = wxyz_matrices(q_est[:, [6, 3, 4, 5]])  # Pinocchio's (x y z w)
        log["est_pos"] = q_est[:, 0:3]
        log["est_vel_W"] = np.einsum("nij,nj->ni", R_est, stack_rows(vs, -1)[:, 0:3])
        log["est_rot_err"] = rotation_errors(R_est, R)

    def evaluate(self, ctx: Context):
        p = ctx.params
        pos = ctx.series("base_pos")
        vel = ctx.series("base_vel_W")
        moving = ctx.series("moving").astype(bool)
        feet, stance = ctx.series("feet"), ctx.series("stance")
        slip = stance_slip(stance, ctx.series("slide_vel"), 1.0 / ctx.control_rate)
        travel = centre_travel(stance, feet)
        est_err = ctx.series("est_pos") - pos
        rot = ctx.series("est_rot_err")
        vel_err = vel[moving, 0] - self._p(p, "speed") if moving.any() else np.zeros(1)
        before_turn = ~ctx.series("turning").astype(bool)
        turn = np.deg2rad(self._p(p, "turn_deg"))
        yaw = np.unwrap(ctx.series("yaw"))
        metrics = {
            "distance_m": float(pos[before_turn][-1, 0] - pos[0, 0]) if before_turn.any() else 0.0,
            "vel_err_rms_mps": float(np.sqrt(np.mean(vel_err**2))),
            "max_stance_slip_m": slip,
            "max_foot_centre_travel_m": travel,
            "est_pos_drift_m": float(np.linalg.norm(est_err[-1])),
            "est_rot_err_max_rad": float(np.abs(rot[:, 0:2]).max()),
            "est_yaw_drift_rad": float(abs(rot[-1, 2])),
            "estimator_in_loop": bool(self._p(p, "estimator_in_loop")),
            "max_base_tilt_rad": float(ctx.series("tilt").max()),  # the true base's, from the vertical
            "footholds_lost": len(self.planner.lost_footholds),  # stance feet that lost the ground
            "footholds_off_bends": len(self.planner.bend_moves),  # footholds moved off a crest
            **grip_metrics(ctx, self.planner.grip),
        }
        # the walk stops where the estimator says the distance is covered, so the true distance
        # may fall short by the estimator's drift, which may be up to 5 % of it
        ok = metrics["distance_m"] >= self.target_distance(p) - max(0.05, 0.05 * self.target_distance(p))
        if turn != 0.0:
            metrics["yaw_err_rad"] = float(yaw[-1] - yaw[0] - turn)
            ok = ok and abs(metrics["yaw_err_rad"]) <= np.deg2rad(5.0)
        return metrics, bool(ok)

    def estimator_contacts(self) -> list[bool]:
        """The planner's: a stance foot once it has settled after touchdown."""
        return self.planner.estimator_contacts()

    def plots(self, ctx: Context, out_dir: str):
        return locomotion_plots(ctx, out_dir, self.name)


def grip_metrics(ctx: Context, grip) -> dict:
    """The friction estimate (``mu_est`` per tick), its slip detections, and a stop it made.

    ``stopped_upright``: the run ends with the true base at rest (under 5 cm/s) and less than
    0.35 rad from upright (a controlled stop, or simply the walk's end).
    """
    mu = ctx.series("mu_est")
    events = grip.estimator.slip_events
    tilt, vel = ctx.series("tilt"), ctx.series("base_vel_W")
    return {
        "mu_est_min": float(mu.min()),
        "mu_est_final": float(mu[-1]),
        "slip_detections": len(events),
        "probe_slips": sum(1 for e in events if e[3]),
        "slips_off_plane": len(grip.estimator.off_plane_events),  # not read as friction
        "grip_stop": grip.stopped,  # why it stopped ("": it did not)
        "grip_stopped": bool(grip.stopped),
        "stopped_upright": bool(tilt[-1] < 0.35 and np.linalg.norm(vel[-1]) < 0.05),
        "careful_descents": grip.planner.steep.entries,  # the careful walk down a steep ramp (planning.steep)
    }


def locomotion_plots(ctx: Context, out_dir: str, name: str) -> list[str]:
    """Velocity tracking, foot heights with contact phases, estimated vs true base position."""
    import os

    from pronghorn.scenarios.plotting import plt, save_figure

    t = ctx.series("time")
    paths = []
    # velocity: command (base yaw frame, forward) vs true and estimated (world)
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t, ctx.series("cmd")[:, 0], "k--", lw=1.2, label="command v_x")
    ax.plot(t, ctx.series("base_vel_W")[:, 0], lw=1.0, label="true v_x")
    ax.plot(t, ctx.series("est_vel_W")[:, 0], lw=1.0, alpha=0.8, label="estimated v_x")
    ax.set(xlabel="time [s]", ylabel="velocity [m/s]", title=f"{name}: velocity tracking")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(os.path.join(out_dir, f"{name}_velocity.png"))
    save_figure(fig, paths[-1])
    # foot heights, stance phases shaded
    feet, stance = ctx.series("feet"), ctx.series("stance").astype(bool)
    fig, axes = plt.subplots(4, 1, figsize=(7, 6), sharex=True)
    for k, (ax, leg) in enumerate(zip(axes, ctx.robot.foot_names, strict=True)):
        ax.plot(t, feet[:, k, 2] * 1000, lw=1.0)
        ax.fill_between(t, 0, 1, where=stance[:, k], transform=ax.get_xaxis_transform(), color="0.88", lw=0)
        ax.set_ylabel(f"{leg} z [mm]")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{name}: foot heights (grey: planner stance)")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    paths.append(os.path.join(out_dir, f"{name}_feet.png"))
    save_figure(fig, paths[-1])
    # estimated vs true base position
    pos, est = ctx.series("base_pos"), ctx.series("est_pos")
    fig, axes = plt.subplots(3, 1, figsize=(7, 5.5), sharex=True)
    for i, (ax, axis) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(t, pos[:, i], lw=1.2, label="true")
        ax.plot(t, est[:, i], "--", lw=1.0, label="EKF")
        ax.set_ylabel(f"{axis} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{name}: estimated vs true base position")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    paths.append(os.path.join(out_dir, f"{name}_estimate.png"))
    save_figure(fig, paths[-1])
    return paths


def _stance_phases(stance_k: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) tick ranges of one foot's stance phases."""
    edges = np.diff(np.concatenate(([0], stance_k.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def stance_slip(stance: np.ndarray, slide_vel: np.ndarray, dt: float) -> float:
    """Largest sliding distance of a foot during one stance phase [m].

    The tangential velocity of the material point in contact (NaN while the sphere does
    not touch) is integrated over each planned stance phase, restarting at every lift-off:
    the distance the foot slid on the ground. Rolling (the sphere's centre moving while its
    contact point does not slide) is not slip; ``centre_travel`` measures that.
    """
    worst = 0.0
    for k in range(stance.shape[1]):
        for i0, i1 in _stance_phases(stance[:, k]):
            step = slide_vel[i0:i1, k] * dt
            step[~np.isfinite(step).all(axis=1)] = 0.0  # no contact: nothing slides
            worst = max(worst, float(np.linalg.norm(np.cumsum(step, axis=0), axis=1).max()))
    return worst


def centre_travel(stance: np.ndarray, feet: np.ndarray) -> float:
    """Largest horizontal displacement of a foot sphere's centre within one stance phase [m]."""
    worst = 0.0
    for k in range(stance.shape[1]):
        for i0, i1 in _stance_phases(stance[:, k]):
            worst = max(worst, float(np.linalg.norm(feet[i0:i1, k, :2] - feet[i0, k, :2], axis=1).max()))
    return worst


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
                **_tuning(self.gait),
            }
        )
        return d
