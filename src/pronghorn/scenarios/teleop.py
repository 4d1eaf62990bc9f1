"""``haptic``: teleoperate a fore foot against a wall; the operator feels the eq. 12 estimate.

The robot stands in front of a plate, goes on three legs (``ManipulationMode``, with the
robot's manipulator foot: the left fore), and a simulated haptic device (``ScriptedDevice``)
pushes the foot forward through the bounded mapping until it meets the plate, holds, and pulls
back; the foot is then put down and the robot returns to a stand. The EKF on the simulated IMU
and encoders is the state source.

Metrics: ``force_est_err_rel`` (|F̂ − F_sim| / |F_sim| averaged over the steady contact, the
last ``haptic.hold_s − 0.5`` s of the hold), ``max_foot_force_n`` (the simulator's contact force
on the foot), ``max_device_force_n`` against the device's ``device_limit_n``,
``max_torque_step_nm`` (largest torque change of one tick), ``back_to_stand``.
Success: force error ≤ 15 %, device force never above its limit, the mode back in a stand.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from pronghorn.estimation.contact_observer import MomentumObserver
from pronghorn.haptics import MappingParams, ScriptedDevice, filter_gain
from pronghorn.modes.teleop import TeleopLink
from pronghorn.planning.manipulation import ManipulationMode, ManipulationParams, ManipulationRefused
from pronghorn.scenarios.base import Context
from pronghorn.scenarios.common import (
    contacts_now,
    hold_stand,
    off_limits_contacts,
    stack_rows,
    standing_state,
    torque_steps,
)
from pronghorn.scenarios.terrain import _box
from pronghorn.scenarios.walk import EstimatedScenario
from pronghorn.sim.world import flat_ground

_ZERO3 = np.zeros(3)  # no force sent to the device yet (read only)


class Haptic(EstimatedScenario):
    name = "haptic"
    description = (
        "teleoperate the left fore foot against a wall with a simulated haptic device; eq. 12 force feedback"
    )

    def default_params(self):
        return {
            "haptic": {
                "wall_gap": 0.10,  # from the lifted foot's sphere surface to the plate [m]
                "push": 0.20,  # device travel forward (beyond the plate: the force bound holds) [m]
                "approach_s": 2.0,
                "hold_s": 2.5,
                "device_limit_n": 12.0,
                "force_scale": 0.2,
                "max_offset": 0.06,
                "start_s": 0.5,
                "axes": "xyz",  # shank axes under teleoperation: any of x y z roll pitch yaw
            }
        }

    def duration(self, params):
        p = ManipulationParams()
        lifted = params["haptic.start_s"] + p.shift_s + p.settle_s + p.unload_s + p.lift_s
        tele = 2 * params["haptic.approach_s"] + params["haptic.hold_s"] + 0.5
        back = p.place_s + 2.0 + p.unload_s + p.shift_s + p.settle_s
        return lifted + tele + back + 0.5

    def initial_state(self, ctx: Context):
        self.q0, v0 = standing_state(ctx)
        return self.q0, v0

    def scene(self, params):
        def build(spec):
            flat_ground(spec, params["sim.friction"])
            # a plate in front of the manipulator foot only (beside the body), its face wall_gap
            # ahead of the sphere of the lifted foot
            x_face = default_stand()[0][0] + 0.03 + params["haptic.wall_gap"]
            _box(spec, "plate", (x_face + 0.05, 0.30, 0.20), (0.05, 0.13, 0.18), params["sim.friction"])

        return [build]

    def setup(self, ctx: Context) -> None:
        p = ctx.params
        hold_stand(ctx, self.q0)
        mask = axes_mask(p["haptic.axes"])
        self.mode = ManipulationMode(
            ctx.robot, ctx.ctrl, ctx.kin, ctx.tasks, params=ManipulationParams(mask=mask)
        )
        foot = self.mode.foot
        ctx.tasks[foot] = self.mode.task
        self.start_estimator(ctx)
        self._sim_t = 0.0
        limit = float(p["haptic.device_limit_n"])
        self.device = ScriptedDevice(self._script, lambda: self._sim_t, max_force_n=limit)
        self.link = TeleopLink(
            self.device,
            MappingParams(
                force_scale=float(p["haptic.force_scale"]), max_offset_m=float(p["haptic.max_offset"])
            ),
            foot=foot,
            hip=ctx.robot.hip_frame(foot),
            observer=MomentumObserver(ctx.robot),
            legs=ctx.robot.foot_names,
        )
        self._stopped = False
        # what observe appends to, and a view of MuJoCo's evaluation sensors (it stays where it is)
        series = tuple(ctx.log.setdefault(k, []) for k in ("haptic_raw", "haptic_ticks"))
        self._series = series + (ctx.sim.truth_view(), contacts_now(ctx.sim))
        self.refusal = ""

    def _script(self, t: float):
        """Device handle: engaged, forward over approach_s, hold, back over approach_s."""
        p = self._p
        if self.link.t_engaged is None:
            return np.zeros(3), None, False
        a = float(p["haptic.approach_s"])
        s = t - self.link.t_engaged
        push = float(p["haptic.push"])
        if s < 0.2:
            return np.zeros(3), None, True
        s -= 0.2
        if s < a:
            x = push * _smooth(s / a)
        elif s < a + float(p["haptic.hold_s"]):
            x = push
        else:
            x = push * (1.0 - _smooth((s - a - float(p["haptic.hold_s"])) / a))
        return np.array([x, 0.0, 0.0]), None, True

    def estimator_contacts(self) -> list[bool]:
        return self.mode.estimator_contacts()

    def update(self, ctx: Context, t, q, v) -> None:
        self._p = ctx.params
        p = ctx.params
        mode = self.mode
        if mode.state == "stand" and not self._stopped and t >= p["haptic.start_s"]:
            try:
                mode.start(t, q, v, list(mode.legs))
            except ManipulationRefused as refused:  # retried each tick; the reason is reported
                self.refusal = str(refused)
        mode.update(t, self._dt, q, v)
        if mode.state == "manipulate":
            self._sim_t = t
            self.link.step(ctx.kin, mode, t, q, self._dt, v=v, frame=ctx.frame)
            done = t - self.link.t_engaged >= 0.2 + 2 * p["haptic.approach_s"] + p["haptic.hold_s"] + 0.3
            if done:
                mode.stop()
                self._stopped = True
                self.link.release()

    def observe(self, ctx: Context, t) -> None:
        # raw snapshots only (``finish`` derives the series): the evaluation sensors (the foot's
        # centre and contact force, the feet's contact counts), and what only the robot side knows
        # this tick (the mode, its force estimate, the device's force, the engagement time)
        rows, ticks, truth, contacts = self._series
        mode, forces = self.mode, self.device.forces
        rows.append(truth.copy())
        f_dev = forces[-1][1] if forces else _ZERO3
        fed = self.link.force.copy()  # the force fed back (the observer's)
        ticks.append(
            (
                t,
                mode.state,
                mode.force_estimate(),
                fed,
                self.link.saturated,
                f_dev,
                self.link.t_engaged,
                contacts(),
            )
        )

    def finish(self, ctx: Context) -> None:
        """The series the metrics and plots read, from the raw snapshots (vectorized, once)."""
        log, sim = ctx.log, ctx.sim
        rows = log.get("haptic_raw", [])
        if not rows:
            return
        truth = stack_rows(rows, -1)
        t, state, f_est, f_fed, saturated, f_dev, engaged, contacts = zip(*log["haptic_ticks"], strict=True)
        log["time"], log["state"] = np.array(t), np.array(state)
        log["f_est"], log["f_dev"] = stack_rows(f_est, 3), stack_rows(f_dev, 3)
        log["f_fed"], log["saturated"] = stack_rows(f_fed, 3), np.array(saturated)
        foot = self.mode.foot
        log["f_sim"] = sim.decode_truth_forces(truth, [foot])[:, 0]
        log["foot"] = sim.decode_truth_centres(truth, [foot])[:, 0]
        log["tau_step"] = torque_steps(ctx.series("tau"))  # the controller's torques (the runner's series)
        engaged = np.array([np.nan if e is None else e for e in engaged])
        p = ctx.params
        s = log["time"] - engaged - 0.2 - p["haptic.approach_s"]  # from the hold's start
        log["holding"] = (0.5 <= s) & (s <= p["haptic.hold_s"])  # the steady contact (never before engaging)
        log["other_contacts"] = off_limits_contacts(sim, list(contacts), truth, ctx.robot.foot_names)

    def evaluate(self, ctx: Context):
        f_sim, f_est = ctx.series("f_sim"), ctx.series("f_est")
        hold = ctx.series("holding").astype(bool)
        state = ctx.series("state")
        manip = np.isin(state, ["lift", "manipulate", "place"])
        contact = hold & (np.linalg.norm(f_sim, axis=1) > 5.0)
        # the force the operator feels (the observer's since issue 20) and eq. 12 (the paper's), per
        # sample as they are (unfiltered) over the steady contact
        rel, rel_mean = force_errors(f_sim[contact], ctx.series("f_fed")[contact])
        rel_eq12, rel_mean_eq12 = force_errors(f_sim[contact], f_est[contact])
        f_dev = np.linalg.norm(ctx.series("f_dev"), axis=1)
        metrics = {
            "force_fed_err_rel": rel,
            "force_fed_mean_err_rel": rel_mean,
            "force_est_err_rel": rel_eq12,
            "force_est_mean_err_rel": rel_mean_eq12,
            "steady_contact_s": float(contact.sum() / ctx.control_rate),
            "mean_contact_force_n": float(np.linalg.norm(f_sim[contact], axis=1).mean())
            if contact.any()
            else 0.0,
            "max_foot_force_n": float(np.linalg.norm(f_sim[manip], axis=1).max()) if manip.any() else 0.0,
            "max_device_force_n": float(f_dev.max()) if len(f_dev) else 0.0,
            "device_limit_n": float(self.device.max_force_n),
            "max_torque_step_nm": float(ctx.series("tau_step").max()),
            "back_to_stand": bool(state[-1] == "stand" and self._stopped),
            "body_contacts": int(ctx.series("other_contacts").max()),
            "refusal": self.refusal,
            **feedback_metrics(ctx, f_sim, state == "manipulate", self.link.params, self.device.max_force_n),
        }
        ok = (
            rel <= 0.15
            and metrics["steady_contact_s"] >= 1.0
            and metrics["max_device_force_n"] <= metrics["device_limit_n"]
            and metrics["back_to_stand"]
        )
        return metrics, bool(ok)

    def plots(self, ctx: Context, out_dir: str):
        return force_plots(ctx, out_dir, self.name, self.device.max_force_n)


AXES = ("x", "y", "z", "roll", "pitch", "yaw")


def axes_mask(spec: str) -> tuple[bool, ...]:
    """'xyz', 'xyz roll pitch', 'all' … → a 6-flag task mask; an unknown axis is an error."""
    words = spec.replace(",", " ").split()
    if spec.strip() == "all":
        return (True,) * 6
    names = []
    for w in words:
        names += list(w) if set(w) <= {"x", "y", "z"} else [w]
    bad = [n for n in names if n not in AXES]
    if bad or not names:
        raise ValueError(f"bad shank axes '{spec}' (use any of: {' '.join(AXES)}, or 'all')")
    return tuple(a in names for a in AXES)


@cache
def default_stand(lower_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The default robot's manipulator foot's sphere centre and its hip in the nominal stand.

    The base over the origin at its standing height less ``lower_m`` (the three-legged stance
    lowers it by ``ManipulationParams.lower_m``); read-only, computed once per ``lower_m``. The
    scenes are built before the simulator (and its robot) exists: they are laid out for the
    default robot.
    """
    from pronghorn import _core
    from pronghorn.control import core_model
    from pronghorn.model import load_robot

    robot = load_robot()
    kin = _core.Kinematics(core_model(robot))
    q = np.zeros(robot.nq)
    q[6], q[7:] = 1.0, robot.q_stand
    q[2] = robot.standing_height - lower_m
    kin.compute(q, np.zeros(robot.nq - 1))
    foot = np.array(kin.frame_pose(robot.manipulator)[0])
    hip = np.array(kin.frame_pose(robot.hip_frame(robot.manipulator))[0])
    foot.flags.writeable = hip.flags.writeable = False
    return foot, hip


def lowpass(f: np.ndarray, hz: float, dt: float) -> np.ndarray:
    """The feedback's first-order filter (``HapticMapping.feedback``) over a series of forces."""
    alpha = filter_gain(hz, dt)
    out, y = np.zeros_like(f, dtype=float), np.zeros(3)
    for i, x in enumerate(f):
        y = y + alpha * (x - y)
        out[i] = y
    return out


def feedback_metrics(
    ctx: Context, f_sim: np.ndarray, window: np.ndarray, params, device_limit_n: float
) -> dict:
    """The force fed back (``f_fed``) and eq. 12 (``f_est``) against the simulated force.

    Both after the feedback's filter (``params.force_filter_hz``), over the samples of
    ``window`` where the simulated force is above 5 N: the mean of the per-sample relative
    errors (``*_err_rel``), their 95th percentile and the relative error of the mean force
    (``*_err_mean_rel``). The device's saturated ticks, in all and while the simulated force
    was below what the device can render (its limit over the force scale).
    """
    dt = 1.0 / ctx.control_rate
    norm = np.linalg.norm(f_sim, axis=1)
    on = window & (norm > 5.0)
    out: dict = {"force_samples": int(on.sum())}
    for name, key in (("feedback", "f_fed"), ("eq12", "f_est")):
        f = lowpass(ctx.series(key), params.force_filter_hz, dt)
        if on.sum() < 10:
            out.update({f"{name}_err_rel": float("inf"), f"{name}_err_p95_rel": float("inf")})
            out[f"{name}_err_mean_rel"] = float("inf")
            continue
        e = np.linalg.norm(f[on] - f_sim[on], axis=1) / norm[on]
        mean_sim = f_sim[on].mean(axis=0)
        out[f"{name}_err_rel"] = float(e.mean())
        out[f"{name}_err_p95_rel"] = float(np.percentile(e, 95))
        out[f"{name}_err_mean_rel"] = float(
            np.linalg.norm(f[on].mean(axis=0) - mean_sim) / np.linalg.norm(mean_sim)
        )
    saturated = ctx.series("saturated").astype(bool)
    renderable = device_limit_n / params.force_scale if params.force_scale > 0.0 else np.inf
    out["device_saturated_ticks"] = int(saturated.sum())
    out["device_saturated_below_limit_ticks"] = int((saturated & (norm < renderable)).sum())
    return out


def force_errors(f_sim: np.ndarray, f_est: np.ndarray) -> tuple[float, float]:
    """Eq. 12 error relative to the simulated force: per sample (its noise counts), and of the mean.

    Both ``inf`` with fewer than 10 samples.
    """
    if len(f_sim) < 10:
        return float("inf"), float("inf")
    per_sample = np.linalg.norm(f_est - f_sim, axis=1) / np.linalg.norm(f_sim, axis=1)
    mean_sim = f_sim.mean(axis=0)
    return float(per_sample.mean()), float(
        np.linalg.norm(f_est.mean(axis=0) - mean_sim) / np.linalg.norm(mean_sim)
    )


def force_plots(ctx: Context, out_dir: str, name: str, limit: float) -> list[str]:
    """The simulated foot force, the force fed back (the observer's) and eq. 12's; the device's."""
    import os

    from pronghorn.scenarios.plotting import plt, save_figure

    t = ctx.series("time")
    f_sim, f_est, f_dev = ctx.series("f_sim"), ctx.series("f_est"), ctx.series("f_dev")
    f_fed = ctx.series("f_fed")
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True)
    for k, axis in enumerate("xyz"):
        (line,) = axes[0].plot(t, f_sim[:, k], lw=1.6, label=f"simulated {axis}")
        c = line.get_color()
        axes[0].plot(t, f_est[:, k], lw=0.6, alpha=0.5, color=c, ls="--", label=f"eq. 12 {axis}")
        axes[0].plot(
            t, f_fed[:, k], lw=0.8, color="k", alpha=0.7, label="fed back (observer)" if k == 0 else None
        )
    axes[0].set_ylabel("foot force [N]")
    axes[0].set_title(f"{name}: simulated contact force, the observer's (fed back) and eq. 12's", fontsize=10)
    axes[0].legend(fontsize=7, ncol=3)
    axes[0].grid(alpha=0.3)
    axes[1].plot(t, np.linalg.norm(f_dev, axis=1), lw=1.2, label="|force sent to the device|")
    axes[1].axhline(limit, color="r", ls=":", label="device limit")
    axes[1].set_ylabel("device force [N]")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=7)
    axes[1].grid(alpha=0.3)
    fig.tight_layout()
    path = os.path.join(out_dir, f"{name}_force.png")
    save_figure(fig, path)
    return [path]


def _smooth(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return 10 * x**3 - 15 * x**4 + 6 * x**5
