"""Closed-loop simulation runner: state source → scenario (plan) → controller → safety → MuJoCo."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pronghorn import _core
from pronghorn.control import core_model, make_controller
from pronghorn.model import load_robot
from pronghorn.model.mjcf import SimContactSettings
from pronghorn.scenarios import get_scenario
from pronghorn.scenarios.base import Context, Params
from pronghorn.scenarios.common import shared_defaults
from pronghorn.sim.world import Simulator

__all__ = ["RunConfig", "RunResult", "TrueStateSource", "build", "run"]


class TrueStateSource:
    """State source that reads the simulator's true state.

    The estimator of a later issue implements the same ``read()``.
    """

    def __init__(self, sim: Simulator):
        self.sim = sim

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) in Pinocchio conventions."""
        return self.sim.state()


@dataclass
class RunConfig:
    """What ``pronghorn run`` was asked to do."""

    scenario: str
    robot: str = "anymal_c"
    duration: float | None = None
    control_rate: float = 400.0
    overrides: list[tuple[str, str]] = field(default_factory=list)
    seed: int = 0
    record: str | None = None
    progress: bool = False
    keep_trajectory: bool = False  # keep MuJoCo qpos per tick (for --viewer replays)


@dataclass
class RunResult:
    """Outcome of a run: the metrics document of SCENARIOS.md and the context for plots."""

    document: dict[str, Any]
    ctx: Context
    scenario: Any = None


def build_params(scenario, overrides: list[tuple[str, str]]) -> Params:
    """Defaults of the scenario plus shared groups, with --set overrides applied."""
    defaults = shared_defaults()
    defaults.update(scenario.default_params())
    params = Params(defaults)
    for key, value in overrides:
        params.set(key, value)
    return params


def build(scenario, params: Params, robot_name: str, control_rate: float) -> tuple[Context, int]:
    """Simulator, controller and kinematics for ``scenario`` set up at its initial state.

    Returns the context and the number of physics steps per control tick.
    """
    if not (10.0 <= control_rate <= 4000.0):
        raise ValueError("--control-rate must be in [10, 4000] Hz")
    robot = load_robot(robot_name)
    # physics step: a divisor of the control period, at most sim.timestep (≥ 1 kHz physics)
    n_sub = max(1, int(np.ceil(1.0 / (control_rate * params["sim.timestep"]) - 1e-9)))
    dt_sim = 1.0 / (control_rate * n_sub)
    if params["sim.cone"] not in ("pyramidal", "elliptic"):
        raise ValueError(f"sim.cone must be pyramidal or elliptic, got '{params['sim.cone']}'")
    contact = SimContactSettings(
        timestep=dt_sim,
        noslip_iterations=params["sim.noslip_iterations"],
        friction=params["sim.friction"],
        cone=params["sim.cone"],
    )
    sim = Simulator(robot, scenario.scene(params), contact)
    ctrl = make_controller(
        robot,
        control_rate,
        mode=params["controller.mode"],
        mu=params["controller.mu"],
        rolling=params["controller.rolling_contacts"],
        tangential_weight=params["controller.tangential_weight"],
        damping=params["controller.damping"],
        chain_sigma=params["controller.chain_sigma"],
    )
    kin = _core.Kinematics(core_model(robot))
    ctx = Context(robot=robot, sim=sim, ctrl=ctrl, kin=kin, params=params, control_rate=control_rate)
    q0, v0 = scenario.initial_state(ctx)
    sim.set_state(q0, v0)
    scenario.setup(ctx)
    return ctx, n_sub


def run(cfg: RunConfig) -> RunResult:
    """Run one scenario headless; raises ValueError on bad configuration."""
    scenario = get_scenario(cfg.scenario)
    params = build_params(scenario, cfg.overrides)
    np.random.seed(cfg.seed)
    if hasattr(scenario, "run_node"):  # a scenario that runs the robot node (orca: a mission)
        return scenario.run_node(cfg, params)
    ctx, n_sub = build(scenario, params, cfg.robot, cfg.control_rate)
    sim, ctrl, robot = ctx.sim, ctx.ctrl, ctx.robot
    source = scenario.state_source(ctx) or TrueStateSource(sim)
    duration = cfg.duration if cfg.duration is not None else scenario.duration(params)
    if not (0.0 < duration <= 3600.0):
        raise ValueError("--duration must be in (0, 3600] s")
    n_ticks = int(round(duration * cfg.control_rate))
    recorder = _open_recorder(cfg, robot, ctx) if cfg.record else None
    tick_us = np.empty(n_ticks)
    part_us = np.empty((n_ticks, 3))  # estimate, plan, control
    statuses = {"OK": 0, "QP_RELAXED": 0, "QP_FAILED": 0}
    fell = False
    wall0 = time.perf_counter()
    last_progress = wall0
    done = 0
    try:
        for i in range(n_ticks):
            t = sim.time
            t0 = time.perf_counter()
            q, v = source.read()
            t1 = time.perf_counter()
            scenario.update(ctx, t, q, v)
            t2 = time.perf_counter()
            status = ctrl.compute(q, v)
            tau = ctrl.tau
            t3 = time.perf_counter()
            tick_us[i] = (t3 - t0) * 1e6
            part_us[i] = (t1 - t0) * 1e6, (t2 - t1) * 1e6, (t3 - t2) * 1e6
            statuses[status.name] += 1
            ctx.record("status", int(status.value))
            ctx.record("tau", tau)
            ctx.record("t", t)
            sim.apply(tau)
            sim.step(n_sub)
            scenario.observe(ctx, sim.time)
            if cfg.keep_trajectory:
                ctx.record("qpos", sim.data.qpos.copy())
            if recorder is not None:
                _record_tick(recorder, ctx, sim, q, v, tau)
            done = i + 1
            if fallen(sim):
                fell = True
                break
            if cfg.progress and time.perf_counter() - last_progress > 0.5:
                last_progress = time.perf_counter()
                rtf = sim.time / (last_progress - wall0)
                print(
                    f"\r  {cfg.scenario}: t = {sim.time:6.2f} / {duration:.2f} s, {rtf:5.1f}x real time",
                    end="",
                    file=sys.stderr,
                    flush=True,
                )
    finally:
        if recorder is not None:
            recorder.close()
        if cfg.progress:
            print("\r" + " " * 70 + "\r", end="", file=sys.stderr, flush=True)
    wall = time.perf_counter() - wall0
    metrics, success = scenario.evaluate(ctx)
    metrics["qp_failures"] = statuses["QP_FAILED"]
    metrics["qp_relaxed"] = statuses["QP_RELAXED"]
    torques = ctx.series("tau")
    metrics["max_torque_ratio"] = float(np.max(np.abs(torques) / robot.effort_limit)) if len(torques) else 0.0
    success = bool(success and not fell and done == n_ticks)
    doc = document(cfg, params, sim.time, success, fell, tick_us[:done], part_us[:done], wall, metrics)
    return RunResult(doc, ctx, scenario)


def document(cfg: RunConfig, params: Params, sim_time, success, fell, ticks, part_us, wall, metrics) -> dict:
    """The metrics document of SCENARIOS.md (``part_us``: estimate, plan, control per tick, or None)."""
    done = len(ticks)
    parts = {}
    if part_us is not None:
        # the tick's parts: state estimate (EKF or true state), plan (the scenario's update:
        # planner and commands), control (the whole-body controller)
        parts = {
            f"{part}_us_median": float(np.median(part_us[:, k])) if done else 0.0
            for k, part in enumerate(("estimate", "plan", "control"))
        }
    return {
        "scenario": cfg.scenario,
        "robot": cfg.robot,
        "success": bool(success),
        "fell": bool(fell),
        "sim_time_s": round(sim_time, 6),
        "control_rate_hz": cfg.control_rate,
        "seed": cfg.seed,
        "params": params.as_dict(),
        "timing": {
            "tick_us_median": float(np.median(ticks)) if done else 0.0,
            "tick_us_p99": float(np.percentile(ticks, 99)) if done else 0.0,
            **parts,
            "real_time_factor": float(sim_time / wall) if wall > 0 else 0.0,
        },
        "metrics": metrics,
    }


def fallen(sim: Simulator) -> bool:
    """The base is down (below 8 cm) or tipped past 72° (the run ends as fallen)."""
    R = sim.base_rotation()
    return bool(sim.data.qpos[2] < 0.08 or R[2, 2] < 0.3)


def _open_recorder(cfg: RunConfig, robot, ctx: Context):
    from pronghorn.record.mcap_log import McapRecorder

    return McapRecorder(
        cfg.record,
        joint_names=list(robot.joint_names),
        contact_names=[c.name for c in robot.contact_points],
        task_names=list(ctx.tasks),
    )


def _record_tick(recorder, ctx: Context, sim: Simulator, q, v, tau) -> None:
    lam = ctx.ctrl.contact_forces
    cmd = {name: lam[3 * i : 3 * i + 3] for i, name in enumerate(ctx.contacts)}
    actual = {c.name: sim.contact_force(c.name) for c in ctx.robot.contact_points if sim.in_contact(c.name)}
    errors = {name: ctx.ctrl.task_error(i) for name, i in ctx.tasks.items()}
    recorder.write(sim.time, q, v, tau, cmd, actual, errors)
