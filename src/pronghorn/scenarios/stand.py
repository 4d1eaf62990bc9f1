"""``stand``: four feet, hold the nominal pose; optional lateral push on the base."""

from __future__ import annotations

import numpy as np

from pronghorn.geometry import wxyz_matrices
from pronghorn.scenarios.base import Context, Scenario
from pronghorn.scenarios.common import (
    add_task,
    base_gains,
    rotation_errors,
    set_ref,
    stack_rows,
    standing_state,
)
from pronghorn.scenarios.plotting import plot_series


class Stand(Scenario):
    name = "stand"
    description = "four feet, hold the nominal pose; optional lateral push (stand.push_n, stand.push_s)"

    def default_params(self):
        return {
            "stand": {"push_n": 0.0, "push_s": 0.2, "push_at": 1.0, "recover_tol_m": 0.01, "recover_s": 2.0}
        }

    def duration(self, params):
        return params["stand.push_at"] + params["stand.push_s"] + params["stand.recover_s"] + 1.0

    def initial_state(self, ctx: Context):
        q, v = standing_state(ctx)
        self.p_ref = q[0:3].copy()
        self.R_ref = np.eye(3)
        return q, v

    def setup(self, ctx: Context) -> None:
        add_task(ctx, "base", "base", [True] * 6, 1, base_gains(ctx))
        ctx.set_contacts([f.name for f in ctx.robot.feet])
        set_ref(ctx, "base", self.p_ref, self.R_ref)
        # what observe appends to, and a view of MuJoCo's qpos (its buffer stays where it is)
        self._series = (
            ctx.log.setdefault("time", []),
            ctx.log.setdefault("base_qpos", []),
            ctx.sim.data.qpos[0:7],
        )

    def update(self, ctx: Context, t, q, v) -> None:
        p = ctx.params
        t0, t1 = p["stand.push_at"], p["stand.push_at"] + p["stand.push_s"]
        ctx.sim.push_base(np.array([0.0, p["stand.push_n"], 0.0]) if t0 <= t < t1 else np.zeros(3))

    def observe(self, ctx: Context, t) -> None:
        # raw snapshots only (``finish`` derives the series): the time and the true base pose
        times, poses, pose = self._series
        times.append(t)
        poses.append(pose.copy())

    def finish(self, ctx: Context) -> None:
        """The series the metrics and plots read, from the raw poses (vectorized, once)."""
        log = ctx.log
        poses = log.get("base_qpos", [])
        if not poses:
            return
        qpos = stack_rows(poses, 7)
        log["time"], log["base_pos"] = np.array(log["time"]), qpos[:, 0:3]
        log["base_rot_err"] = rotation_errors(wxyz_matrices(qpos[:, 3:7]), self.R_ref)

    def evaluate(self, ctx: Context):
        p = ctx.params
        t = ctx.series("time")
        err = ctx.series("base_pos") - self.p_ref
        norm = np.linalg.norm(err, axis=1)
        rot = np.linalg.norm(ctx.series("base_rot_err"), axis=1)
        push_end = p["stand.push_at"] + p["stand.push_s"]
        after = t >= push_end
        outside = np.nonzero(after & (norm > p["stand.recover_tol_m"]))[0]
        recovery = float(t[outside[-1]] - push_end) if len(outside) else 0.0
        metrics = {
            "base_pos_err_rms_m": float(np.sqrt(np.mean(norm**2))),
            "base_pos_err_max_m": float(norm.max()),
            "base_rot_err_rms_rad": float(np.sqrt(np.mean(rot**2))),
            "recovery_time_s": recovery,
            "final_base_pos_err_m": float(norm[-1]),
        }
        ok = recovery <= p["stand.recover_s"] and t[-1] >= push_end + p["stand.recover_s"]
        return metrics, bool(ok)

    def plots(self, ctx: Context, out_dir: str):
        err_mm = (ctx.series("base_pos") - self.p_ref) * 1000
        return [
            plot_series(
                out_dir,
                "stand_base_error",
                ctx.series("time"),
                err_mm,
                ["x", "y", "z"],
                "base position error [mm]",
                "stand: base position error",
            )
        ]
