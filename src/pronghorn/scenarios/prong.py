"""``prong`` and ``prong2`` (paper §IV-B, Fig. 7): body-ground contact.

The robot starts crouched on its four feet with the torso pitched nose-down
(and, for ``prong``, rolled so that only the left prong can reach the ground),
lowers the torso until the prong touches (detected in the simulation), then
switches the contact set to prong(s) + rear feet and lifts the fore feet, which
are held (``prong``) or moved (``prong2``) in the air while the torso rotates
about the prong contact. The base task is orientation-only: on a prong, the
base position is tied to its orientation by the contact.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin

from pronghorn.scenarios.base import Context, Scenario, min_jerk, rot_exp
from pronghorn.scenarios.common import (
    add_task,
    base_gains,
    foot_gains,
    pyramid_violation,
    rot_error,
    rpy,
    set_ref,
)
from pronghorn.scenarios.plotting import save_figure, time_series

REAR = ["LH", "RH"]
FORE = ["LF", "RF"]


def _leg_ik(model, data, q, foot_frame: str, target: np.ndarray, joints: slice) -> None:
    """Damped Newton on one leg's three joints so that the foot point reaches ``target``.

    Tries a few knee-bent starting guesses (bounded steps keep each on its knee branch).
    """
    fid = model.getFrameId(foot_frame)
    sl = slice(7 + joints.start, 7 + joints.stop)
    start = q[sl].copy()
    sign = np.sign(start[2]) or -1.0  # keep the knee direction of the nominal stance
    for guess in (
        start,
        np.array([start[0], -sign * 1.0, sign * 2.0]),
        np.array([start[0], -sign * 0.3, sign * 1.2]),
    ):
        q[sl] = guess
        for _ in range(300):
            pin.framesForwardKinematics(model, data, q)
            err = data.oMf[fid].translation - target
            if np.linalg.norm(err) < 1e-9:
                return
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3, 6:][:, joints]
            dq = -np.linalg.solve(J.T @ J + 1e-6 * np.eye(3), J.T @ err)
            q[sl] += dq * min(1.0, 0.1 / max(np.abs(dq).max(), 1e-12))
    raise ValueError(f"prone pose: {foot_frame} cannot reach {target.round(3)}")


class _ProneBase(Scenario):
    """Shared prone set-up; subclasses define the contact set and the motion."""

    prongs: list[str] = []
    group = "prong"

    def default_params(self):
        return {
            self.group: {
                "pitch": 0.15,
                "roll": -0.25 if len(self.prongs) == 1 else 0.0,
                "amplitude": 0.1,
                "period": 3.0,
                "clearance": 0.01,
                "lower_s": 0.6,
                "lift": 0.05,
                "lift_s": 0.5,
                "fore_reach": 0.35,
                "feet_motion": 0.0,
            }
        }

    # -- geometry of the start
    def initial_state(self, ctx: Context):
        p = ctx.params
        g = self.group
        robot = ctx.robot
        model = pin.buildModelFromUrdf(robot.urdf_path, pin.JointModelFreeFlyer())
        for c in robot.contact_points:
            parent = model.getFrameId(c.parent_frame)
            f = model.frames[parent]
            model.addFrame(
                pin.Frame(
                    c.name,
                    f.parentJoint,
                    parent,
                    f.placement * pin.SE3(np.eye(3), np.array(c.offset)),
                    pin.FrameType.OP_FRAME,
                )
            )
        data = model.createData()
        R = rot_exp(np.array([p[f"{g}.roll"], 0, 0])) @ rot_exp(np.array([0, p[f"{g}.pitch"], 0]))
        q = np.zeros(19)
        q[3:7] = pin.Quaternion(R).coeffs()
        q[7:] = robot.q_stand
        pin.framesForwardKinematics(model, data, q)
        lowest = min(self._prong_names(), key=lambda n: data.oMf[model.getFrameId(n)].translation[2])
        prong = robot.contact(lowest)
        z_prong = data.oMf[model.getFrameId(lowest)].translation[2]
        q[2] = prong.radius + p[f"{g}.clearance"] - z_prong
        pin.framesForwardKinematics(model, data, q)
        for i, f in enumerate(robot.feet):
            hip = data.oMf[model.getFrameId(f"{f.name}_HAA", pin.FrameType.JOINT)].translation
            side = 1.0 if f.name[0] == "L" else -1.0
            x = hip[0] + (p[f"{g}.fore_reach"] if f.name in FORE else -0.05)
            target = np.array([x, hip[1] + side * 0.145, f.radius])  # the leg's lateral offset
            _leg_ik(model, data, q, f.name, target, slice(3 * i, 3 * i + 3))
        self.R0 = R
        return q, np.zeros(18)

    def _prong_names(self) -> list[str]:
        return self.prongs

    def _times(self, p):
        g = self.group
        t_rot = p[f"{g}.lower_s"] + p[f"{g}.lift_s"] + 0.3
        return t_rot, t_rot + self.rotation_time(p)

    def rotation_time(self, p) -> float:
        raise NotImplementedError

    def duration(self, params):
        return self._times(params)[1] + 0.3

    # -- control
    def setup(self, ctx: Context) -> None:
        kp, kd = base_gains(ctx)
        add_task(ctx, "base", "base", [True] * 6, 1, (kp, kd))
        for f in FORE:
            add_task(ctx, f, f, [True, True, True, False, False, False], 0, foot_gains(ctx))
            ctx.ctrl.set_task_active(ctx.tasks[f], False)
        ctx.set_contacts([f.name for f in ctx.robot.feet])
        q, _ = ctx.sim.state()
        ctx.kin.compute(q, np.zeros(18))
        self.p_base0 = np.array(ctx.kin.frame_pose("base")[0])
        self.prone = False
        self.t_prone = None
        self.rank_samples: list[int] = []
        self.violations: list[float] = []
        self.R_ref = self.R0

    def update(self, ctx: Context, t, q, v) -> None:
        p = ctx.params
        g = self.group
        if not self.prone:
            # lower the torso on four feet until the prong touches (from the simulation)
            s, ds, dds = min_jerk(t, 0.0, p[f"{g}.lower_s"])
            drop = np.array([0.0, 0.0, -(p[f"{g}.clearance"] + 0.01)])
            set_ref(
                ctx,
                "base",
                self.p_base0 + s * drop,
                self.R0,
                np.r_[ds * drop, 0, 0, 0],
                np.r_[dds * drop, 0, 0, 0],
            )
            if all(ctx.sim.in_contact(n) for n in self.prongs) or t >= p[f"{g}.lower_s"]:
                self._go_prone(ctx, t, q)
        if self.prone:
            self._prone_refs(ctx, t)
            self.rank_samples.append(ctx.ctrl.contact_rank)

    def _go_prone(self, ctx: Context, t, q) -> None:
        self.prone = True
        self.t_prone = t
        ctx.set_contacts(self.prongs + REAR)
        ctx.ctrl.set_task_mask(ctx.tasks["base"], [False, False, False, True, True, True])
        ctx.kin.compute(q, np.zeros(18))
        self.R_ref = np.array(ctx.kin.frame_pose("base")[1])
        self.fore0 = {f: np.array(ctx.kin.frame_pose(f)[0]) for f in FORE}
        self.prong0 = {n: ctx.sim.site_position(n) for n in self.prongs + REAR}
        for f in FORE:
            ctx.ctrl.set_task_active(ctx.tasks[f], True)

    def foot_reference(self, t, f):
        p = self._p
        g = self.group
        s, ds, dds = min_jerk(t, self.t_prone, self.t_prone + p[f"{g}.lift_s"])
        up = np.array([0.0, 0.0, p[f"{g}.lift"]])
        pos, vel, acc = self.fore0[f] + s * up, ds * up, dds * up
        t_rot, t_end = self._times(p)
        a = p[f"{g}.feet_motion"]
        if a > 0 and t_rot <= t <= t_end:
            w = 2 * np.pi / p[f"{g}.period"]
            ph = w * (t - t_rot)
            pos = pos + a * np.array([np.sin(ph), 0.0, 1 - np.cos(ph)])
            vel = vel + a * w * np.array([np.cos(ph), 0.0, np.sin(ph)])
            acc = acc + a * w * w * np.array([-np.sin(ph), 0.0, np.cos(ph)])
        return pos, vel, acc

    def base_orientation(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """R_d, ω_d, ω̇_d (world) of the torso rotation sequence."""
        raise NotImplementedError

    def _prone_refs(self, ctx: Context, t) -> None:
        self._p = ctx.params
        R_d, w_d, dw_d = self.base_orientation(t)
        set_ref(ctx, "base", np.zeros(3), R_d, np.r_[0, 0, 0, w_d], np.r_[0, 0, 0, dw_d])
        self._R_d = R_d
        for f in FORE:
            pos, vel, acc = self.foot_reference(t, f)
            set_ref(ctx, f, pos, np.eye(3), np.r_[vel, 0, 0, 0], np.r_[acc, 0, 0, 0])

    def _rotation(self, t, axes_W: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One sine period about each axis in turn (world axes), amplitude from params."""
        p = self._p
        g = self.group
        t_rot, _ = self._times(p)
        T, a = p[f"{g}.period"], p[f"{g}.amplitude"]
        k = int((t - t_rot) // T) if t >= t_rot else -1
        if k < 0 or k >= len(axes_W):
            return self.R_ref, np.zeros(3), np.zeros(3)
        w = 2 * np.pi / T
        tau = t - t_rot - k * T
        s, ds, dds = a * np.sin(w * tau), a * w * np.cos(w * tau), -a * w * w * np.sin(w * tau)
        axis = axes_W[k]
        return rot_exp(s * axis) @ self.R_ref, ds * axis, dds * axis

    # -- measurements
    def observe(self, ctx: Context, t) -> None:
        if not self.prone:
            return
        sim = ctx.sim
        t_rot, t_end = self._times(ctx.params)
        ctx.record("time", t)
        ctx.record("rot_err", rot_error(sim.base_rotation(), self._R_d))
        ctx.record("fore_err", np.array([sim.site_position(f) - self.foot_reference(t, f)[0] for f in FORE]))
        ctx.record("slip", np.array([sim.site_position(n) - self.prong0[n] for n in self.prongs + REAR]))
        ctx.record("others", len(sim.robot_touches_world_except(set(self.prongs + REAR))))
        ctx.record("lambda_z", ctx.ctrl.contact_forces.reshape(-1, 3)[:, 2].copy())
        self.violations.append(pyramid_violation(ctx.ctrl.contact_forces, ctx.ctrl.mu))

    def evaluate(self, ctx: Context):
        p = ctx.params
        if not self.prone:
            return {"prone": False}, False
        t_rot, t_end = self._times(p)
        t = ctx.series("time")
        win = (t >= t_rot) & (t <= t_end)
        rot = ctx.series("rot_err")[win]
        fore = np.linalg.norm(ctx.series("fore_err"), axis=2)[t >= self.t_prone + p[f"{self.group}.lift_s"]]
        slip = np.linalg.norm(ctx.series("slip")[:, :, 0:2], axis=2)
        ranks = np.bincount(self.rank_samples)
        rms = np.sqrt(np.mean(rot**2, axis=0))
        metrics = {
            "contact_rank": int(np.argmax(ranks)),
            "base_rot_err_rms_rad": rpy(rms),
            "base_rot_err_max_rad": rpy(np.abs(rot).max(axis=0)),
            "fore_feet_pos_err_max_m": float(fore.max()),
            "prong_slip_max_m": float(slip[:, : len(self.prongs)].max()),
            "rear_feet_slip_max_m": float(slip[:, len(self.prongs) :].max()),
            "pyramid_violation_max_n": float(max(self.violations)),
            "other_body_contacts": int(ctx.series("others").sum()),
            "prone_at_s": float(self.t_prone),
            "completed": bool(t[-1] >= t_end),
        }
        ok = (
            metrics["completed"]
            and metrics["contact_rank"] == self.expected_rank
            and self.rot_ok(rms, np.abs(rot).max(axis=0))
            and metrics["fore_feet_pos_err_max_m"] <= 0.010
            and metrics["prong_slip_max_m"] <= 0.005
            and metrics["pyramid_violation_max_n"] <= 1e-6
        )
        return metrics, bool(ok)

    def rot_ok(self, rms, mx) -> bool:
        return bool((rms <= 0.02).all())

    def plots(self, ctx: Context, out_dir: str):
        t = ctx.series("time")
        if len(t) == 0:
            return []
        paths = [os.path.join(out_dir, f"{self.name}_orientation_error.png")]
        save_figure(
            time_series(
                t,
                ctx.series("rot_err"),
                ["roll", "pitch", "yaw"],
                "error [rad]",
                f"{self.name}: torso orientation error about the prong (Fig. 7)",
                self._times(ctx.params),
            ),
            paths[-1],
        )
        paths.append(os.path.join(out_dir, f"{self.name}_fore_feet_error.png"))
        save_figure(
            time_series(
                t,
                np.linalg.norm(ctx.series("fore_err"), axis=2) * 1000,
                FORE,
                "error [mm]",
                f"{self.name}: fore feet position error",
            ),
            paths[-1],
        )
        paths.append(os.path.join(out_dir, f"{self.name}_normal_forces.png"))
        save_figure(
            time_series(
                t,
                ctx.series("lambda_z"),
                self.prongs + REAR,
                "λ*_z [N]",
                f"{self.name}: commanded normal forces",
            ),
            paths[-1],
        )
        return paths


class Prong(_ProneBase):
    name = "prong"
    description = (
        "torso on one prong + rear feet; fore feet held in the air; roll, pitch, yaw about the prong"
    )
    prongs = ["prong_left"]
    group = "prong"
    expected_rank = 9

    def rotation_time(self, p) -> float:
        return 3 * p["prong.period"]

    def base_orientation(self, t):
        R = self.R_ref
        return self._rotation(t, [R[:, 0], R[:, 1], R[:, 2]])


class Prong2(_ProneBase):
    name = "prong2"
    description = (
        "torso on both prongs + rear feet (rank 11); pitches about the prong axis while the fore feet move"
    )
    prongs = ["prong_left", "prong_right"]
    group = "prong2"
    expected_rank = 11

    def default_params(self):
        d = super().default_params()
        d["prong2"]["feet_motion"] = 0.02
        d["prong2"]["fore_reach"] = 0.30
        d["prong2"]["cycles"] = 2
        return d

    def rotation_time(self, p) -> float:
        return p["prong2.cycles"] * p["prong2.period"]

    def base_orientation(self, t):
        axis = self.R_ref[:, 1]  # the line through the two prongs
        n = int(self._p["prong2.cycles"])
        return self._rotation(t, [axis] * n)
