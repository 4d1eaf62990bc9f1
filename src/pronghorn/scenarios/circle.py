"""``circle`` (paper §IV-A, Figs. 3–6): a fore foot held in 5D while the base circles.

Phases: (1) on four feet, the base moves over the support triangle of the other three
and lowers; (2) the robot's manipulator foot (the left fore) leaves the contact set and
its shank pose (5D, yaw relaxed) lifts the foot; (3) the foot is held fixed in the world
while the base tracks a circle in x–y at constant height (feedforward velocity and
acceleration).
"""

from __future__ import annotations

import numpy as np

from pronghorn.scenarios.base import Context, Scenario, min_jerk
from pronghorn.scenarios.common import (
    add_base_tasks,
    add_task,
    foot_gains,
    frame_pose,
    rotation_errors,
    rpy,
    set_base_ref,
    set_ref,
    stack_rows,
    standing_state,
    xyz,
)
from pronghorn.scenarios.plotting import plot_series

MASK_5D = [True, True, True, True, True, False]  # yaw relaxed


class Circle(Scenario):
    name = "circle"
    description = "left fore foot held in 5D (yaw relaxed) while the base tracks a circle in x-y"

    def default_params(self):
        return {
            "circle": {
                "radius": 0.05,
                "period": 4.0,
                "laps": 3,
                "lower": 0.06,
                "lift": 0.08,
                "shift_s": 1.5,
                "lift_s": 1.0,
            }
        }

    def _times(self, p):
        t_lift = p["circle.shift_s"]
        t_circle = t_lift + p["circle.lift_s"] + 0.25
        t_end = t_circle + p["circle.laps"] * p["circle.period"]
        return t_lift, t_circle, t_end

    def duration(self, params):
        return self._times(params)[2] + 0.25

    def initial_state(self, ctx: Context):
        q, v = standing_state(ctx)
        self.foot = ctx.robot.manipulator  # lifted; the others stand
        self.stance = [f for f in ctx.robot.foot_names if f != self.foot]
        self.q0 = q
        self.p_base0 = q[0:3].copy()
        feet = {f.name: frame_pose(ctx, q, f.name)[0] for f in ctx.robot.feet}
        centroid = np.mean([feet[n] for n in self.stance], axis=0)
        p = ctx.params
        # circle centre over the support-triangle centroid; the circle starts at angle 0
        self.center = np.array([centroid[0] - p["circle.radius"], centroid[1], q[2] - p["circle.lower"]])
        self.p_start = self.center + np.array([p["circle.radius"], 0.0, 0.0])
        self.p_foot0, self.R_foot0 = frame_pose(ctx, q, self.foot)
        return q, v

    def setup(self, ctx: Context) -> None:
        add_base_tasks(ctx)
        foot = self.foot
        add_task(ctx, foot, foot, MASK_5D, 0, foot_gains(ctx))
        ctx.ctrl.set_task_active(ctx.tasks[foot], False)
        ctx.set_contacts([f.name for f in ctx.robot.feet])
        self.lifted = False
        # the MuJoCo site frame differs from the controller's by a constant rotation
        ctx.sim.set_state(self.q0)
        self.C_site = self.R_foot0.T @ ctx.sim.site_rotation(foot)
        # what observe appends to, and views of MuJoCo's buffers (they stay where they are)
        d, site = ctx.sim.data, ctx.sim.contact_sites
        views = (d.qpos[0:3], d.site_xpos[site[foot]], d.site_xmat[site[foot]])
        views += tuple(d.site_xpos[site[n]] for n in self.stance)
        series = tuple(ctx.log.setdefault(k, []) for k in ("time", "circle_refs", "circle_raw"))
        self._series = series + (views,)

    def base_reference(self, t):
        p = ctx_params = self._p
        t_lift, t_circle, t_end = self._times(p)
        s, ds, dds = min_jerk(t, 0.0, t_lift)
        pos = self.p_base0 + s * (self.p_start - self.p_base0)
        vel = ds * (self.p_start - self.p_base0)
        acc = dds * (self.p_start - self.p_base0)
        if t >= t_circle:
            w = 2 * np.pi / ctx_params["circle.period"]
            phi = w * (min(t, t_end) - t_circle)
            r = ctx_params["circle.radius"]
            pos = self.center + r * np.array([np.cos(phi), np.sin(phi), 0.0])
            if t < t_end:
                vel = r * w * np.array([-np.sin(phi), np.cos(phi), 0.0])
                acc = -r * w * w * np.array([np.cos(phi), np.sin(phi), 0.0])
            else:
                vel = acc = np.zeros(3)
        return pos, vel, acc

    def foot_reference(self, t):
        t_lift = self._p["circle.shift_s"]
        s, ds, dds = min_jerk(t, t_lift, t_lift + self._p["circle.lift_s"])
        up = np.array([0.0, 0.0, self._p["circle.lift"]])
        return self.p_foot0 + s * up, ds * up, dds * up

    def update(self, ctx: Context, t, q, v) -> None:
        self._p = ctx.params
        pos, vel, acc = self.base_reference(t)
        set_base_ref(ctx, pos, np.eye(3), np.r_[vel, 0, 0, 0], np.r_[acc, 0, 0, 0])
        if not self.lifted and t >= ctx.params["circle.shift_s"]:
            self.lifted = True
            # the foot is held at the pose it has when it leaves the ground
            self.p_foot0, self.R_foot0 = frame_pose(ctx, q, self.foot)
            ctx.set_contacts(self.stance)
            ctx.ctrl.set_task_active(ctx.tasks[self.foot], True)
        if self.lifted:
            fp, fv, fa = self.foot_reference(t)
            set_ref(ctx, self.foot, fp, self.R_foot0, np.r_[fv, 0, 0, 0], np.r_[fa, 0, 0, 0])
        self._ref = (pos, self.foot_reference(t)[0], self.R_foot0)  # what observe records

    def observe(self, ctx: Context, t) -> None:
        # raw snapshots only (``finish`` derives the series): the time, this tick's references
        # (set by update) and one row of MuJoCo's buffers (base position, foot site pose, stance sites)
        times, refs, rows, views = self._series
        times.append(t)
        refs.append(self._ref)
        rows.append(np.concatenate(views))

    def finish(self, ctx: Context) -> None:
        """The series the metrics and plots read, from the raw rows (vectorized, once)."""
        log = ctx.log
        rows = log.get("circle_raw", [])
        if not rows:
            return
        raw = stack_rows(rows, -1)
        base_ref, foot_ref, R_foot0 = zip(*log["circle_refs"], strict=True)
        log["time"] = np.array(log["time"])
        log["base_pos"], log["base_ref"] = raw[:, 0:3], stack_rows(base_ref, 3)
        log["foot_pos"], log["foot_ref"] = raw[:, 3:6], stack_rows(foot_ref, 3)
        R_foot = raw[:, 6:15].reshape(-1, 3, 3) @ self.C_site.T
        log["foot_rot_err"] = rotation_errors(R_foot, stack_rows(R_foot0, 3, 3))
        log["stance_pos"] = raw[:, 15:24].reshape(-1, len(self.stance), 3)

    def evaluate(self, ctx: Context):
        p = ctx.params
        t_lift, t_circle, t_end = self._times(p)
        t = ctx.series("time")
        hold = (t >= t_circle) & (t <= t_end)
        if not hold.any():
            return {"completed": False}, False
        foot_err = (ctx.series("foot_pos") - ctx.series("foot_ref"))[hold]
        rot_err = ctx.series("foot_rot_err")[hold]
        base_err = (ctx.series("base_pos") - ctx.series("base_ref"))[hold]
        stance = ctx.series("stance_pos")
        lifted = t >= t_lift
        slip = np.linalg.norm((stance[lifted] - stance[lifted][0])[:, :, 0:2], axis=2).max()
        pos_max = np.abs(foot_err).max(axis=0)
        rot_max = np.abs(rot_err).max(axis=0)
        base_rms = float(np.sqrt(np.mean(np.sum(base_err**2, axis=1))))
        metrics = {
            "foot_pos_err_max_m": xyz(pos_max),
            "foot_rot_err_max_rad": rpy(rot_max),
            "base_pos_err_rms_m": base_rms,
            "base_pos_err_rms_axis_m": xyz(np.sqrt(np.mean(base_err**2, axis=0))),
            "max_stance_slip_m": float(slip),
            "laps": int(p["circle.laps"]),
            "completed": bool(t[-1] >= t_end),
        }
        ok = (
            metrics["completed"]
            and (pos_max <= 0.005).all()
            and rot_max[0] <= 0.02
            and rot_max[1] <= 0.02
            and rot_max[2] > max(rot_max[0], rot_max[1])
            and base_rms <= 0.010
        )
        return metrics, bool(ok)

    def plots(self, ctx: Context, out_dir: str):
        _, t_circle, t_end = self._times(ctx.params)
        t, shade = ctx.series("time"), (t_circle, t_end)
        positions = np.c_[ctx.series("base_pos"), ctx.series("foot_pos")]
        foot_err_mm = (ctx.series("foot_pos") - ctx.series("foot_ref")) * 1000
        return [
            plot_series(
                out_dir,
                "circle_positions",
                t,
                positions,
                ["base x", "base y", "base z", "foot x", "foot y", "foot z"],
                "position [m]",
                f"circle: base and {self.foot} foot positions (Fig. 3)",
                shade,
            ),
            plot_series(
                out_dir,
                "circle_foot_position_error",
                t,
                foot_err_mm,
                ["x", "y", "z"],
                "error [mm]",
                f"circle: {self.foot} foot position error (Fig. 4)",
                shade,
            ),
            plot_series(
                out_dir,
                "circle_foot_orientation_error",
                t,
                ctx.series("foot_rot_err"),
                ["roll", "pitch", "yaw (relaxed)"],
                "error [rad]",
                f"circle: {self.foot} foot orientation error (Fig. 5)",
                shade,
            ),
        ]
