"""``prong`` and ``prong2`` (paper §IV-B, Fig. 7): body-ground contact.

The robot starts lying on its prong(s) and rear feet, torso pitched nose-down
(and, for ``prong``, rolled so that only the left prong reaches the ground), its
fore feet in the air. The start posture is searched so that no other collision
geometry touches the ground and no leg is near a singularity (a foot close to
the axis of its leg's first joint leaves a direction no task controls).
The torso then rotates about the prong contact while the fore feet are held
(``prong``: roll, pitch, yaw) or moved (``prong2``: pitch about the prong axis).
The base task is orientation-only: on a prong the base position is tied to its
orientation by the contact. Lowering onto the prongs from a stand is the prone
mode of a later issue.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from pronghorn.geometry import wxyz_matrices
from pronghorn.planning.prone import prone_refusal
from pronghorn.scenarios.base import Context, Scenario, rot_exp
from pronghorn.scenarios.common import (
    add_task,
    base_gains,
    contacts_now,
    foot_gains,
    off_limits_contacts,
    pyramid_violations,
    rotation_errors,
    rpy,
    set_ref,
    stack_rows,
)
from pronghorn.scenarios.plotting import plot_series


def _leg_slice(robot, leg: str) -> slice:
    """The leg's joints among the actuated ones: consecutive, as Pinocchio numbers a chain depth-first.

    A slice, not an index list: the IK's Jacobian columns as a view keep its rounding (an index
    list changed the start posture by 1e-16 rad and the metrics in their last digits).
    """
    k = robot.leg_joints(leg)
    if k != list(range(k[0], k[0] + len(k))):
        raise ValueError(f"the joints of leg {leg} are not consecutive in the model: {k}")
    return slice(k[0], k[0] + len(k))


def _leg_ik(model, data, q, foot_frame: str, target: np.ndarray, joints: slice, guess: np.ndarray) -> bool:
    """Damped Newton on one leg's three joints from ``guess``; True when the foot point reaches ``target``."""
    fid = model.getFrameId(foot_frame)
    sl = slice(7 + joints.start, 7 + joints.stop)
    q[sl] = guess
    for _ in range(150):
        pin.framesForwardKinematics(model, data, q)
        err = data.oMf[fid].translation - target
        if np.linalg.norm(err) < 1e-7:
            return True
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3, 6:][:, joints]
        dq = -np.linalg.solve(J.T @ J + 1e-6 * np.eye(3), J.T @ err)
        q[sl] += dq * min(1.0, 0.3 / max(np.abs(dq).max(), 1e-12))
        # stay inside the joint limits (MuJoCo enforces the URDF's)
        q[sl] = np.clip(q[sl], model.lowerPositionLimit[sl] + 0.02, model.upperPositionLimit[sl] - 0.02)
    return False


def _leg_conditioning(model, data, q, foot_frame: str, joints: slice) -> float:
    """Smallest singular value [m/rad] of the foot's 3 × 3 leg Jacobian (0 at a singularity)."""
    fid = model.getFrameId(foot_frame)
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3, 6:][:, joints]
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def _leg_clearance(sim, q: np.ndarray, leg: str, skip_foot: bool) -> float:
    """Smallest distance [m] between the leg's collision geoms and the world (MuJoCo)."""
    sim.set_state(q)
    m, d = sim.model, sim.data
    bodies = {m.jnt_bodyid[m.joint(name).id] for name in sim.robot.legs[leg]}  # what its joints move
    world = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
    foot = sim.contact_geoms[leg]
    best = 1.0
    fromto = np.zeros(6)
    for g in range(m.ngeom):
        if m.geom_bodyid[g] not in bodies or (skip_foot and g == foot):
            continue
        for w in world:
            best = min(best, mujoco.mj_geomDistance(m, d, g, w, 1.0, fromto))
    return best


def _place_leg(model, data, sim, q, leg: str, targets, min_clearance: float, grounded: bool) -> None:
    """First IK solution over targets × guesses that clears the ground and avoids singularities.

    The smallest singular value of the leg Jacobian must be ≥ 0.12 m/rad: a foot near the axis
    of its leg's first joint would leave a direction that no task controls well.
    """
    joints = _leg_slice(sim.robot, leg)
    nominal = q[7 + joints.start : 7 + joints.stop].copy()
    grid = [
        np.array([a, h, k])
        for a in np.linspace(-1.2, 1.2, 7)
        for h in np.linspace(-2.5, 2.5, 6)
        for k in np.linspace(-2.5, 2.5, 6)
    ]
    grid.sort(key=lambda g: float(np.abs(g - nominal).sum()))  # prefer the nominal branch
    for target in targets:
        for guess in grid[:60]:
            trial = q.copy()
            if not _leg_ik(model, data, trial, leg, target, joints, guess):
                continue
            if _leg_conditioning(model, data, trial, leg, joints) < 0.12:
                continue
            if _leg_clearance(sim, trial, leg, skip_foot=grounded) >= min_clearance:
                q[:] = trial
                return
    raise ValueError(f"prone pose: no collision-free, well-conditioned posture found for {leg}")


def _lain_on(robot, one_prong: bool) -> list[str]:
    """The prongs the torso lies on: the left one alone (the largest lateral offset), or all of them."""
    if one_prong:
        return [max(robot.prongs, key=lambda c: c.offset[1]).name]
    return [c.name for c in robot.prongs]


class _ProneBase(Scenario):
    """Shared prone set-up; subclasses define the contact set and the motion."""

    one_prong = False  # rolled onto the left prong alone, else lying on all of them
    group = "prong"

    def default_params(self):
        return {
            self.group: {
                "pitch": 0.15,
                "roll": -0.25 if self.one_prong else 0.0,
                "amplitude": 0.11,
                "period": 3.0,
                "settle_s": 0.5,
                "fore_reach": 0.2,
                "fore_spread": 0.2,
                "fore_drop": 0.05,
                "fore_clearance": 0.06,
                "rear_dx": 0.1,
                "feet_motion": 0.0,
            }
        }

    # -- geometry of the start
    def initial_state(self, ctx: Context):
        """Lying on the prong(s) and rear feet, fore feet in the air, every other geom clear."""
        p = ctx.params
        g = self.group
        robot = ctx.robot
        if prone_refusal(robot):
            raise ValueError(prone_refusal(robot))
        self.fore, self.hind = list(robot.fore), list(robot.hind)
        self.prongs = _lain_on(robot, self.one_prong)
        model = pin.buildModelFromUrdf(robot.urdf_path, pin.JointModelFreeFlyer())
        for c in robot.contact_points:
            parent = model.getFrameId(c.parent_frame)
            f = model.frames[parent]
            placement = f.placement * pin.SE3(np.eye(3), np.array(c.offset))
            model.addFrame(pin.Frame(c.name, f.parentJoint, parent, placement, pin.FrameType.OP_FRAME))
        data = model.createData()
        R = rot_exp(np.array([p[f"{g}.roll"], 0, 0])) @ rot_exp(np.array([0, p[f"{g}.pitch"], 0]))
        q = np.zeros(robot.nq)
        q[3:7] = pin.Quaternion(R).coeffs()
        q[7:] = robot.q_stand
        pin.framesForwardKinematics(model, data, q)
        z = {n: data.oMf[model.getFrameId(n)].translation[2] for n in self.prongs}
        lowest = min(z, key=z.get)
        q[2] = robot.contact(lowest).radius - z[lowest]
        pin.framesForwardKinematics(model, data, q)
        for f in robot.feet:
            hip = data.oMf[model.getFrameId(robot.legs[f.name][0], pin.FrameType.JOINT)].translation
            side = robot.side(f.name)
            lateral = hip[1] + side * 0.145
            if f.name in self.fore:
                # fore feet out to the side and below the hip: a leg pointing forward keeps its
                # foot close to its first joint's axis (when that runs along x), i.e. near-singular
                targets = [
                    np.array([hip[0] + dx, hip[1] + side * dy, hip[2] - p[f"{g}.fore_drop"]])
                    for dy in (
                        p[f"{g}.fore_spread"],
                        p[f"{g}.fore_spread"] + 0.05,
                        p[f"{g}.fore_spread"] - 0.05,
                    )
                    for dx in (p[f"{g}.fore_reach"], p[f"{g}.fore_reach"] + 0.1, p[f"{g}.fore_reach"] - 0.1)
                ]
                _place_leg(model, data, ctx.sim, q, f.name, targets, p[f"{g}.fore_clearance"], grounded=False)
            else:
                d0 = p[f"{g}.rear_dx"]
                offsets = (d0, d0 - 0.05, d0 + 0.05, d0 - 0.1, d0 - 0.15)
                targets = [np.array([hip[0] + dx, lateral, f.radius]) for dx in offsets]
                _place_leg(model, data, ctx.sim, q, f.name, targets, 0.015, grounded=True)
        self.R0 = R
        return q, np.zeros(robot.nq - 1)

    def _times(self, p):
        t_rot = p[f"{self.group}.settle_s"]
        return t_rot, t_rot + self.rotation_time(p)

    def rotation_time(self, p) -> float:
        raise NotImplementedError

    def duration(self, params):
        return self._times(params)[1] + 0.3

    # -- control
    def setup(self, ctx: Context) -> None:
        kp, kd = base_gains(ctx)
        # on a prong the base position is tied to its orientation: control the orientation only
        add_task(ctx, "base", "base", [False, False, False, True, True, True], 1, (kp, kd))
        robot = ctx.robot
        knee = {f: robot.joint_frame(robot.knee_joint(f)) for f in self.fore}
        for f in self.fore:
            add_task(ctx, f, f, [True, True, True, False, False, False], 0, foot_gains(ctx))
            # lowest level: hold the knee, so a leg whose foot lies near its first joint's axis
            # (a direction no other task sees) does not swing about it
            add_task(ctx, f"{f}_knee", knee[f], [True, True, True, False, False, False], 2, base_gains(ctx))
        ctx.set_contacts(self.prongs + self.hind)
        q, _ = ctx.sim.state()
        ctx.kin.compute(q, np.zeros(robot.nq - 1))
        self.R_ref = np.array(ctx.kin.frame_pose("base")[1])
        self.fore0 = {f: np.array(ctx.kin.frame_pose(f)[0]) for f in self.fore}
        for f in self.fore:
            set_ref(ctx, f"{f}_knee", np.array(ctx.kin.frame_pose(knee[f])[0]), np.eye(3))
        self.contact0 = {n: ctx.sim.site_position(n) for n in self.prongs + self.hind}
        # what observe appends to, and views of MuJoCo's buffers (they stay where they are)
        views = (ctx.sim.data.qpos[3:7], ctx.sim.truth_view())
        series = tuple(ctx.log.setdefault(k, []) for k in ("prone_raw", "prone_ticks"))
        self._series = series + (views, contacts_now(ctx.sim), ctx.ctrl)
        self.rank_samples: list[int] = []
        self.violations = np.zeros(0)  # each tick's pyramid violation (finish)

    def update(self, ctx: Context, t, q, v) -> None:
        self._prone_refs(ctx, t)
        self.rank_samples.append(ctx.ctrl.contact_rank)

    def foot_reference(self, t, f):
        p = self._p
        g = self.group
        pos, vel, acc = self.fore0[f].copy(), np.zeros(3), np.zeros(3)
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
        for f in self.fore:
            pos, vel, acc = self.foot_reference(t, f)
            set_ref(ctx, f, pos, np.eye(3), np.r_[vel, 0, 0, 0], np.r_[acc, 0, 0, 0])

    def _rotation(self, t, axes_W: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One smooth swing each way about each axis in turn (world axes), amplitude from params."""
        p = self._p
        g = self.group
        t_rot, _ = self._times(p)
        T, a = p[f"{g}.period"], p[f"{g}.amplitude"]
        k = int((t - t_rot) // T) if t >= t_rot else -1
        if k < 0 or k >= len(axes_W):
            return self.R_ref, np.zeros(3), np.zeros(3)
        w = 2 * np.pi / T
        tau = t - t_rot - k * T
        # f(x) = sin x − ½ sin 2x: one swing each way, zero velocity at both ends, peak |f| = 1.299
        x, c = w * tau, a / 1.299038105676658
        s = c * (np.sin(x) - 0.5 * np.sin(2 * x))
        ds = c * w * (np.cos(x) - np.cos(2 * x))
        dds = c * w * w * (-np.sin(x) + 2 * np.sin(2 * x))
        axis = axes_W[k]
        return rot_exp(s * axis) @ self.R_ref, ds * axis, dds * axis

    # -- measurements
    def observe(self, ctx: Context, t) -> None:
        # raw snapshots only (``finish`` derives the series): one row of the base quaternion, the
        # evaluation sensors (views of MuJoCo's buffers) and the controller's λ*; the time, this
        # tick's reference and the contacts (ncon: the count of other robot geoms on the ground).
        # λ* alone costs ~8 µs here (its conversion to NumPy, with cold caches after the step)
        rows, ticks, views, contacts, ctrl = self._series
        rows.append(np.concatenate(views + (ctrl.contact_forces,)))
        ticks.append((t, self._R_d, contacts()))

    def finish(self, ctx: Context) -> None:
        """The series the metrics and plots read, from the raw snapshots (vectorized, once)."""
        log, sim = ctx.log, ctx.sim
        rows = log.get("prone_raw", [])
        if not rows:
            return
        raw, n = stack_rows(rows, -1), 4 + sim.truth_view().size  # quaternion, sensors | λ*
        t, R_d, contacts = zip(*log["prone_ticks"], strict=True)
        t, truth, touching = np.array(t), raw[:, 4:n], self.prongs + self.hind
        R = wxyz_matrices(raw[:, 0:4])
        log["time"], log["rot_exc"] = t, rotation_errors(R, self.R_ref)
        log["rot_err"] = rotation_errors(R, stack_rows(R_d, 3, 3))
        centres = sim.decode_truth_centres(truth, self.fore + touching)
        ref = np.stack([self._fore_references(ctx.params, t, f) for f in self.fore], axis=1)
        log["fore_err"] = centres[:, 0 : len(self.fore)] - ref
        log["slip"] = centres[:, len(self.fore) :] - np.array([self.contact0[c] for c in touching])
        log["others"] = off_limits_contacts(sim, list(contacts), truth, touching)
        lam = raw[:, n:].reshape(len(raw), -1, 3)
        log["lambda_z"] = lam[:, :, 2]
        self.violations = pyramid_violations(lam, ctx.ctrl.mu)

    def _fore_references(self, p, t: np.ndarray, f: str) -> np.ndarray:
        """``foot_reference(t, f)``'s position at each of the times t (N × 3)."""
        g = self.group
        pos = np.tile(self.fore0[f], (len(t), 1))
        t_rot, t_end = self._times(p)
        a = p[f"{g}.feet_motion"]
        on = (t_rot <= t) & (t <= t_end)
        if a > 0 and on.any():
            ph = 2 * np.pi / p[f"{g}.period"] * (t[on] - t_rot)
            pos[on] += a * np.stack([np.sin(ph), np.zeros_like(ph), 1 - np.cos(ph)], axis=1)
        return pos

    def evaluate(self, ctx: Context):
        p = ctx.params
        t_rot, t_end = self._times(p)
        t = ctx.series("time")
        win = (t >= t_rot) & (t <= t_end)
        if not win.any():
            return {"completed": False}, False
        rot = ctx.series("rot_err")[win]
        fore = np.linalg.norm(ctx.series("fore_err"), axis=2)
        slip = np.linalg.norm(ctx.series("slip")[:, :, 0:2], axis=2)
        ranks = np.bincount(self.rank_samples)
        rms = np.sqrt(np.mean(rot**2, axis=0))
        metrics = {
            "contact_rank": int(np.argmax(ranks)),
            "base_rot_err_rms_rad": rpy(rms),
            "base_rot_err_max_rad": rpy(np.abs(rot).max(axis=0)),
            "base_rot_excursion_rad": rpy(np.abs(ctx.series("rot_exc")[win]).max(axis=0)),
            "fore_feet_pos_err_max_m": float(fore.max()),
            "prong_slip_max_m": float(slip[:, : len(self.prongs)].max()),
            "rear_feet_slip_max_m": float(slip[:, len(self.prongs) :].max()),
            "pyramid_violation_max_n": float(np.max(self.violations)),
            "other_body_contacts": int(ctx.series("others").sum()),
            "completed": bool(t[-1] >= t_end),
        }
        ok = (
            metrics["completed"]
            and metrics["contact_rank"] == self.expected_rank
            and self.rot_ok(rms, np.abs(rot).max(axis=0))
            and metrics["fore_feet_pos_err_max_m"] <= 0.010
            and metrics["prong_slip_max_m"] <= 0.005
            and metrics["pyramid_violation_max_n"] <= 1e-6
            and all(metrics["base_rot_excursion_rad"][a] >= 0.1 for a in self.rotated_axes)
        )
        return metrics, bool(ok)

    def rot_ok(self, rms, mx) -> bool:
        return bool((rms <= 0.02).all())

    def plots(self, ctx: Context, out_dir: str):
        t = ctx.series("time")
        if len(t) == 0:
            return []
        n, shade = self.name, self._times(ctx.params)
        fore_err_mm = np.linalg.norm(ctx.series("fore_err"), axis=2) * 1000
        rpy_labels = ["roll", "pitch", "yaw"]
        return [
            plot_series(
                out_dir,
                f"{n}_orientation",
                t,
                ctx.series("rot_exc"),
                rpy_labels,
                "rotation from the start [rad]",
                f"{n}: torso rotation about the prong (Fig. 7)",
                shade,
            ),
            plot_series(
                out_dir,
                f"{n}_orientation_error",
                t,
                ctx.series("rot_err"),
                rpy_labels,
                "error [rad]",
                f"{n}: torso orientation error",
                shade,
            ),
            plot_series(
                out_dir,
                f"{n}_fore_feet_error",
                t,
                fore_err_mm,
                self.fore,
                "error [mm]",
                f"{n}: fore feet position error",
            ),
            plot_series(
                out_dir,
                f"{n}_normal_forces",
                t,
                ctx.series("lambda_z"),
                self.prongs + self.hind,
                "λ*_z [N]",
                f"{n}: commanded normal forces",
            ),
        ]


class Prong(_ProneBase):
    name = "prong"
    description = (
        "torso on one prong + rear feet; fore feet held in the air; roll, pitch, yaw about the prong"
    )
    one_prong = True
    group = "prong"
    expected_rank = 9
    rotated_axes = ("roll", "pitch", "yaw")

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
    group = "prong2"
    expected_rank = 11
    rotated_axes = ("pitch",)

    def default_params(self):
        d = super().default_params()
        d["prong2"]["feet_motion"] = 0.02
        d["prong2"]["cycles"] = 2
        return d

    def rotation_time(self, p) -> float:
        return p["prong2.cycles"] * p["prong2.period"]

    def base_orientation(self, t):
        axis = self.R_ref[:, 1]  # the line through the two prongs
        n = int(self._p["prong2.cycles"])
        return self._rotation(t, [axis] * n)
