"""``pronghorn run``: a scenario's references in the robot program's one ``ControlLoop``.

The scenario builds the world (a ``SimIO``), sets up tasks and the estimator, gives the
controller its references each tick (the loop's plan stage) and judges the run from the
simulation's truth (the plant's evaluation port), which the loop itself never reads.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from pronghorn import _core
from pronghorn.control import controller_from_params, core_model
from pronghorn.estimation.state import MocapEstimator
from pronghorn.model import load_robot
from pronghorn.model.scaling import Similarity
from pronghorn.params import Params
from pronghorn.robot.loop import ControlLoop
from pronghorn.safety import SafetyLayer, SafetyParams
from pronghorn.scenarios import get_scenario
from pronghorn.scenarios.base import Context
from pronghorn.scenarios.common import shared_defaults, sim_contact
from pronghorn.scenarios.report import RunConfig, RunResult, document, fallen
from pronghorn.sim.io import IDEAL_SENSORS, SimIO
from pronghorn.sim.world import Simulator

__all__ = ["RunConfig", "RunResult", "build", "build_params", "run"]


def build_params(scenario, overrides: list[tuple[str, str]], robot=None) -> Params:
    """Defaults of the scenario plus shared groups, with --set overrides applied.

    ``robot`` (a ``RobotDescription``): the defaults, tuned on the reference robot, scaled to its
    size and mass (``model.scaling``) before the overrides, which are taken as given.
    """
    defaults = shared_defaults()
    defaults.update(scenario.default_params())
    if robot is not None:
        defaults = Similarity.of(robot).params(defaults)
    params = Params(defaults)
    for key, value in overrides:
        params.set(key, value)
    return params


def build(scenario, params: Params, robot_name: str, control_rate: float) -> Context:
    """Plant (``SimIO``), controller and kinematics for ``scenario``, set up at its initial state.

    The scenario's ``setup`` may start an estimator (``EstimatedScenario.start_estimator``);
    otherwise the robot's frames carry a motion-capture base state from noiseless sensors.
    """
    if not (10.0 <= control_rate <= 4000.0):
        raise ValueError("--control-rate must be in [10, 4000] Hz")
    robot = load_robot(robot_name)
    io = SimIO(robot, scenario.scene(params), sim_contact(params, control_rate), control_rate)
    ctrl = controller_from_params(robot, control_rate, params)
    kin = _core.Kinematics(core_model(robot))
    ctx = Context(robot=robot, io=io, ctrl=ctrl, kin=kin, params=params, control_rate=control_rate)
    q0, v0 = scenario.initial_state(ctx)
    io.sim.set_state(q0, v0)
    scenario.setup(ctx)
    if ctx.estimator is None:
        io.start_sensors(IDEAL_SENSORS, mocap=True)
        ctx.estimator = MocapEstimator()
        ctx.estimator.reset(*io.truth())
    return ctx


class _ScenarioProgram:
    """A scenario's references as the loop's plan stage."""

    def __init__(self, scenario, ctx: Context) -> None:
        self.scenario, self.ctx = scenario, ctx
        self.loop = None  # the ControlLoop (its frame: what the robot measured this tick)
        contacts = getattr(scenario, "estimator_contacts", None)
        self.estimator_contacts = contacts if contacts is not None else (lambda: [True] * 4)

    def plan(self, now, t, q, v):
        self.ctx.frame = self.loop.frame if self.loop is not None else None
        self.scenario.update(self.ctx, t, q, v)
        return None

    def supervise(self, now, q, v, status, tau):
        return tau


def make_safety(robot) -> SafetyLayer:
    """The safety layer of a controller experiment: saturation at the effort limits, joint guards counted.

    The scenarios measure the controller itself, so a joint past its velocity or position limit
    is counted (``joint_limit_ticks``), not damped: damping it changed what they measure (``estop``
    seed 0: the left fore knee no longer crossed its stretched configuration; 114 such ticks, joints at
    up to the 7.5 rad/s limit). The robot node guards them.
    """
    params = SafetyParams(guard_joints=False)
    return SafetyLayer(robot.effort_limit, robot.position_limit, robot.velocity_limit, params)


def run(cfg: RunConfig) -> RunResult:
    """Run one scenario headless; raises ValueError on bad configuration."""
    scenario = get_scenario(cfg.scenario)
    params = build_params(scenario, cfg.overrides, load_robot(cfg.robot))
    np.random.seed(cfg.seed)
    if hasattr(scenario, "run_node"):  # a scenario that runs the robot node (orca: a mission)
        return scenario.run_node(cfg, params)
    ctx = build(scenario, params, cfg.robot, cfg.control_rate)
    sim, ctrl, robot = ctx.sim, ctx.ctrl, ctx.robot
    duration = cfg.duration if cfg.duration is not None else scenario.duration(params)
    if not (0.0 < duration <= 3600.0):
        raise ValueError("--duration must be in (0, 3600] s")
    n_ticks = int(round(duration * cfg.control_rate))
    safety = make_safety(robot)
    program = _ScenarioProgram(scenario, ctx)
    loop = ControlLoop(ctx.io, ctx.estimator, ctrl, safety, program, cfg.control_rate, keep_times=n_ticks)
    program.loop = loop
    recorder = _open_recorder(cfg, robot, ctx) if cfg.record else None
    statuses = {"OK": 0, "QP_RELAXED": 0, "QP_FAILED": 0}
    fell = False
    wall0 = time.perf_counter()
    last_progress = wall0
    done = 0
    try:
        for i in range(n_ticks):
            t = sim.time
            loop.tick()
            status = loop.status
            statuses[status.name] += 1
            ctx.record("status", int(status.value))
            ctx.record("tau", loop.tau_planned)
            ctx.record("t", t)
            scenario.observe(ctx, sim.time)
            if cfg.keep_trajectory:
                ctx.record("qpos", sim.data.qpos.copy())
            if recorder is not None:
                _record_tick(recorder, ctx, sim, loop.q, loop.v, loop.tau)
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
    scenario.finish(ctx)
    wall = time.perf_counter() - wall0
    metrics, success = scenario.evaluate(ctx)
    metrics["qp_failures"] = statuses["QP_FAILED"]
    metrics["qp_relaxed"] = statuses["QP_RELAXED"]
    # ticks with a joint past its velocity or position limit (measured; counted, not damped)
    metrics["joint_limit_ticks"] = safety.guarded_ticks
    torques = ctx.series("tau")
    metrics["max_torque_ratio"] = float(np.max(np.abs(torques) / robot.effort_limit)) if len(torques) else 0.0
    metrics["torque_clipped_ticks"] = loop.clipped_ticks
    success = bool(success and not fell and done == n_ticks)
    doc = document(cfg, params, sim.time, success, fell, loop.times, wall, metrics)
    doc["estimator"] = ctx.estimator.name
    return RunResult(doc, ctx, scenario)


def _open_recorder(cfg: RunConfig, robot, ctx: Context):
    from pronghorn.model.link_tree import LinkTree
    from pronghorn.record.mcap_log import McapRecorder

    return McapRecorder(
        cfg.record,
        joint_names=list(robot.joint_names),
        contact_names=[c.name for c in robot.contact_points],
        task_names=list(ctx.tasks),
        link_tree=LinkTree(robot),  # the tf tree and the URDF: Foxglove draws the robot
    )


def _record_tick(recorder, ctx: Context, sim: Simulator, q, v, tau) -> None:
    lam = ctx.ctrl.contact_forces
    cmd = {name: lam[3 * i : 3 * i + 3] for i, name in enumerate(ctx.contacts)}
    actual = {c.name: sim.contact_force(c.name) for c in ctx.robot.contact_points if sim.in_contact(c.name)}
    errors = {name: ctx.ctrl.task_error(i) for name, i in ctx.tasks.items()}
    recorder.write(sim.time, q, v, tau, cmd, actual, errors)
