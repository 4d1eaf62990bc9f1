"""Pieces shared by the scenarios: standing start, base task, gains, metrics helpers."""

from __future__ import annotations

from functools import partial
from typing import Any

import numpy as np

from pronghorn.control import CONTROLLER_DEFAULTS, standing_on_ground
from pronghorn.geometry import rot_logs
from pronghorn.model.mjcf import SimContactSettings
from pronghorn.scenarios.base import Context, quat_xyzw, rot_log
from pronghorn.sim.io import substeps

ZERO6 = np.zeros(6)

# Elliptic friction cones: MuJoCo's pyramidal cones let a loaded tripod of spheres creep down a
# 30° slope at 4.6 mm/s with μ = 0.8 (force ratio 0.58), even with noslip; elliptic ones hold it
# to 35° (tests/sim/test_friction_cone.py), as Coulomb friction does.
SIM_DEFAULTS: dict[str, Any] = {
    "friction": 0.8,
    "noslip_iterations": 10,
    "timestep": 0.0005,
    "cone": "elliptic",
}


def sim_contact(params, control_rate: float) -> SimContactSettings:
    """The physics settings of the ``sim.*`` parameters.

    The physics step is a divisor of the control period, at most ``sim.timestep`` (≥ 1 kHz).
    """
    if params["sim.cone"] not in ("pyramidal", "elliptic"):
        raise ValueError(f"sim.cone must be pyramidal or elliptic, got '{params['sim.cone']}'")
    return SimContactSettings(
        timestep=1.0 / (control_rate * substeps(control_rate, params["sim.timestep"])),
        noslip_iterations=params["sim.noslip_iterations"],
        friction=params["sim.friction"],
        cone=params["sim.cone"],
    )


def shared_defaults() -> dict[str, dict[str, Any]]:
    """The ``controller`` and ``sim`` parameter groups."""
    return {"controller": dict(CONTROLLER_DEFAULTS), "sim": dict(SIM_DEFAULTS)}


def standing_state(ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    """Nominal stance with the foot spheres resting on z = 0."""
    return standing_on_ground(ctx.robot, ctx.kin, ctx.robot.q_stand)


def base_gains(ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    """Base task gains from the controller parameter group."""
    p = ctx.params
    kp = np.array([p["controller.base_kp"]] * 3 + [p["controller.base_rot_kp"]] * 3)
    kd = np.array([p["controller.base_kd"]] * 3 + [p["controller.base_rot_kd"]] * 3)
    return kp, kd


def foot_gains(ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    """Foot / shank task gains."""
    p = ctx.params
    return np.full(6, p["controller.foot_kp"]), np.full(6, p["controller.foot_kd"])


def add_task(ctx: Context, name: str, frame: str, mask: list[bool], priority: int, gains) -> int:
    """Create a task, register it under ``name`` and set its gains."""
    i = ctx.ctrl.add_task(frame, mask, priority)
    ctx.ctrl.set_task_gains(i, *gains)
    ctx.tasks[name] = i
    return i


def set_ref(ctx: Context, name: str, p: np.ndarray, R: np.ndarray, v=ZERO6, a=ZERO6) -> None:
    """Reference of a registered task."""
    ctx.ctrl.set_task_reference(ctx.tasks[name], p, quat_xyzw(R), v, a)


def frame_pose(ctx: Context, q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """Pose of a frame at configuration q (kinematics of the core)."""
    ctx.kin.compute(q, np.zeros(ctx.robot.nq - 1))
    p, R = ctx.kin.frame_pose(frame)
    return np.array(p), np.array(R)


def rot_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """World-axis rotation error log(R R_dᵀ) = [roll, pitch, yaw] components."""
    return rot_log(R @ R_d.T)


def xyz(v: np.ndarray) -> dict[str, float]:
    """Vector → {x, y, z} dict of floats."""
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def rpy(v: np.ndarray) -> dict[str, float]:
    """Vector → {roll, pitch, yaw} dict of floats."""
    return {"roll": float(v[0]), "pitch": float(v[1]), "yaw": float(v[2])}


def pyramid_violation(lam: np.ndarray, mu: float) -> float:
    """Largest violation of the 4-edge inner pyramid by λ* (flat contacts, normal +z) [N]."""
    if lam.size == 0:
        return 0.0
    f = lam.reshape(-1, 3)
    ms = mu / np.sqrt(2.0)
    viol = np.concatenate([-f[:, 2], np.abs(f[:, 0]) - ms * f[:, 2], np.abs(f[:, 1]) - ms * f[:, 2]])
    return float(max(0.0, viol.max()))


def add_base_tasks(ctx: Context) -> list[str]:
    """Base task(s) for the controller mode.

    ``paper`` mode or ``controller.base_split=false``: one 6D base task (in ``paper`` mode
    with eq. 10 as printed). Otherwise (``prioritized``, the default): base
    position at level 1 and base orientation at level 2, so that when the swing
    level leaves the base fewer than 6 DoF (a 5D foot on three legs leaves 4), the
    position is tracked exactly and the orientation takes what is left.
    """
    kp, kd = base_gains(ctx)
    if ctx.params["controller.mode"] == "paper" or not ctx.params["controller.base_split"]:
        add_task(ctx, "base", "base", [True] * 6, 1, (kp, kd))
        return ["base"]
    add_task(ctx, "base", "base", [True, True, True, False, False, False], 1, (kp, kd))
    add_task(ctx, "base_rot", "base", [False, False, False, True, True, True], 2, (kp, kd))
    return ["base", "base_rot"]


def set_base_ref(ctx: Context, p: np.ndarray, R: np.ndarray, v=ZERO6, a=ZERO6) -> None:
    """Reference of the base task(s)."""
    set_ref(ctx, "base", p, R, v, a)
    if "base_rot" in ctx.tasks:
        set_ref(ctx, "base_rot", p, R, v, a)


def hold_stand(ctx: Context, q0: np.ndarray) -> None:
    """Base tasks holding the stand pose at q0, on all four feet (until a mode takes the base)."""
    add_base_tasks(ctx)
    ctx.set_contacts([f.name for f in ctx.robot.feet])
    set_base_ref(ctx, q0[0:3], np.eye(3))


def contacts_now(sim):
    """What a metrics observer records each tick for ``off_limits_contacts`` (a callable).

    ``ncon`` where every contact pairs one robot geom with the world (``off_limits_contacts``
    then takes the spheres' contacts from the evaluation sensors), else a copy of the contacts'
    geom pairs.
    """
    d = sim.data
    if sim.contacts_pair_robot_with_world():
        return partial(getattr, d, "ncon")  # no Python frame: a tick's every microsecond counts
    return lambda: d.contact.geom.copy()


def off_limits_contacts(sim, recorded: list, truth_rows: np.ndarray, allowed) -> np.ndarray:
    """Per tick, ``len(sim.robot_touches_world_except(allowed))``, from what ``contacts_now`` recorded.

    Either ncon less the allowed spheres' found counts (their contact sensors in ``truth_rows``,
    the ticks' ``truth_contacts``), or the geom pairs counted (a few array operations over the
    run instead of a Python loop over the contacts each tick).
    """
    if sim.contacts_pair_robot_with_world():
        return np.asarray(recorded, dtype=np.int64) - sim.decode_truth_found(truth_rows, allowed).sum(axis=1)
    off_limits = sim.model.geom_bodyid != 0  # robot geoms (both geoms of each contact count)
    off_limits[[sim.contact_geoms[a] for a in allowed]] = False
    return contacts_per_tick(recorded, lambda pairs: off_limits[pairs].sum(axis=1))


def contacts_per_tick(pairs: list[np.ndarray], counted) -> np.ndarray:
    """Per tick, the sum of ``counted`` (M × 2 geom pairs → M counts) over its recorded contacts.

    ``pairs``: one (ncon, 2) copy of MuJoCo's ``contact.geom`` a tick.
    """
    sizes = np.fromiter(map(len, pairs), dtype=np.int64, count=len(pairs))
    if not sizes.any():
        return np.zeros(len(pairs), dtype=np.int64)
    per_pair = counted(np.concatenate(pairs))
    ticks = np.repeat(np.arange(len(pairs)), sizes)
    return np.bincount(ticks, weights=per_pair, minlength=len(pairs)).astype(np.int64)


def rotation_errors(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """``rot_error`` of stacks (N × 3 × 3, R_d one or N rotations) → N × 3."""
    return rot_logs(R @ np.swapaxes(R_d, -1, -2))


def pyramid_violations(lam: np.ndarray, mu: float) -> np.ndarray:
    """``pyramid_violation`` of each tick's λ* (N × k × 3) → N [N]."""
    if lam.size == 0:
        return np.zeros(len(lam))
    ms = mu / np.sqrt(2.0)
    fx, fy, fz = lam[..., 0], lam[..., 1], lam[..., 2]
    viol = np.concatenate([-fz, np.abs(fx) - ms * fz, np.abs(fy) - ms * fz], axis=1)
    return np.maximum(0.0, viol.max(axis=1))


def stack_rows(rows: list, *shape: int) -> np.ndarray:
    """Equal-size arrays recorded one a tick as one array (len(rows), *shape): one concatenate."""
    return np.concatenate(rows).reshape(len(rows), *shape)


def torque_steps(tau: np.ndarray) -> np.ndarray:
    """Each tick's largest joint-torque change from the tick before (0 at the first) [N m]."""
    steps = np.zeros(len(tau))
    if len(tau) > 1:
        steps[1:] = np.abs(np.diff(tau, axis=0)).max(axis=1)
    return steps
