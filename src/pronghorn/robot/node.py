"""The robot side: simulator (or a hardware interface), estimator, planner, controller, safety.

``RobotNode`` runs one control tick at a time and takes operator commands from any thread
(``submit``: the Zenoh callbacks of ``pronghorn.robot.server``), so that it can be driven in
process by tests and missions, or over the network by ``pronghorn robot``. Each tick:

1. drain the command queue: decode → gate (lease, replay, freshness) → the current mode;
2. operator link: no lease holder with fresh heartbeats for ``safety.link_timeout_s`` while
   an operator mode is active → a category 1 stop;
3. EKF on the simulated IMU and encoders → planner (the velocity command, dropped once older
   than its expiry) → whole-body controller → safety layer (stop sequence, fall and deadline
   checks, guards, saturation) → simulator.

Modes (``pronghorn_msgs/ModeCommand``): ``semi`` (the operator gives the base velocity, gait, μ,
base height), ``autonomous`` (the mission executor gives them; an operator's ``pause``/takeover
preempts it) and ``teleop`` (the base holds its stance; a foot under haptic control, next).
Inputs that do not belong to the current mode are ignored and counted. A switch is applied at a
tick boundary and goes through the planner (the velocity ramps, gaits change at all-feet-down).
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pronghorn.comm.authority import CommandGate, GateParams
from pronghorn.comm.messages import MessageError, decode_command
from pronghorn.haptics.network import accept_sample
from pronghorn.planning.footstep import VelocityLimits
from pronghorn.planning.gait import GAITS
from pronghorn.planning.manipulation import ManipulationRefused
from pronghorn.runner import build, build_params
from pronghorn.safety import SafetyLayer, SafetyParams
from pronghorn.scenarios.base import Context, quat_matrix
from pronghorn.scenarios.walk import LEGS, Trot, Walk

__all__ = ["RobotNode", "NodeConfig"]

ACCEL = np.array([0.5, 0.5, 1.0])  # base acceleration limit of the commands [m/s², m/s², rad/s²]
STAND_AFTER_S = 1.0  # no velocity command this long: stand (watchdog settling: 1.18 s; at 0.3 s, 1.42 s)
DECEL = np.array([2.0, 2.0, 3.0])  # ... when slowing down (an expired command stops in < 0.5 s)
MAX_QP_FAILURES = 20  # consecutive failed QPs (50 ms at 400 Hz): a category 1 stop


@dataclass
class NodeConfig:
    """What a ``RobotNode`` simulates and how it is guarded."""

    robot: str = "anymal_c"
    control_rate: float = 400.0
    seed: int = 0
    overrides: list[tuple[str, str]] = field(default_factory=list)
    gate: GateParams = field(default_factory=GateParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    mode: str = "semi"
    # whether repeated deadline misses stop the robot; None: only when the node runs on wall time
    # (``pronghorn robot``). On simulated time the wall-clock duration of a tick says nothing about
    # the robot (measured: a CI build beside the in-process tests made them stop at random).
    deadline_stop: bool | None = None


def _tuned(scenario, limits: VelocityLimits) -> dict:
    """A gait's timing and swing gains as its scenario tuned them, and the velocity it is good for."""
    p = scenario.default_params()[scenario.group]
    keys = ("period", "duty", "step_height", "horizontal_end")
    return dict({k: p[k] for k in keys}, kp=p["swing_kp"], kd=p["swing_kd"], limits=limits)


# per gait: the walk and trot scenarios' tuning, and the velocity the gait is good for
# (measured: a static walk commanded 0.3 m/s fell after 3 s)
GAIT_SETUP = {
    "stand": dict(limits=VelocityLimits(vx=0.0, vy=0.0, wz=0.0)),
    "static_walk": _tuned(Walk(), VelocityLimits(vx=0.15, vy=0.08, wz=0.3)),
    "trot": _tuned(Trot(), VelocityLimits(vx=0.5, vy=0.2, wz=0.5)),
}


def make_gait(name: str):
    """The gait ``name`` with the node's tuned timing (ValueError when unknown)."""
    if name not in GAIT_SETUP:
        raise ValueError(f"unknown gait '{name}' (valid: {', '.join(GAIT_SETUP)})")
    g = GAIT_SETUP[name]
    if name == "stand":
        return GAITS["stand"]()
    return GAITS[name](period=g["period"], duty=g["duty"], step_height=g["step_height"])


class _Operated(Walk):
    """The walk scenario's set-up (gaits, planner, EKF) with the node as its command source."""

    name = "operated"

    def __init__(self, node: RobotNode) -> None:
        self.node = node
        self._gait = ""

    def duration(self, params):
        return 3600.0

    def update(self, ctx: Context, t, q, v) -> None:
        gait = self.planner.sched.gait.name
        if gait != self._gait:  # switched (at an all-feet-down instant): its limits and gains
            self._gait = gait
            g = GAIT_SETUP[gait]
            self.planner.limits = g["limits"]
            if "kp" in g:
                for leg in LEGS:
                    ctx.ctrl.set_task_gains(self.planner.tasks[leg], np.full(6, g["kp"]), np.full(6, g["kd"]))
                self.planner.params.horizontal_end = g["horizontal_end"]
        self.planner.set_command(*self.node._velocity(t))
        self.planner.update(t, self._dt, q, v)

    def observe(self, ctx: Context, t) -> None:  # no per-tick series: the node runs for hours
        self.sense()


class _HapticInput:
    """The operator's haptic device as the node sees it: validated samples in, force out."""

    def __init__(self, max_force_n: float = 12.0) -> None:
        self.max_force_n = max_force_n
        self.latest = None
        self.force = np.zeros(3)
        self._seq = -1

    def offer(self, payload: bytes) -> str:
        """Take a ``HapticCommand`` (CDR); returns the reason it was dropped, or ''."""
        try:
            self.latest, self._seq = accept_sample(payload, self._seq)
        except MessageError as err:
            return str(err)
        return ""

    def reset(self) -> None:
        """Forget the sample numbering and the last sample (a new lease)."""
        self._seq, self.latest = -1, None

    def read(self):
        out, self.latest = self.latest, None
        return out

    def send_force(self, force_n: np.ndarray) -> None:
        self.force = np.asarray(force_n, dtype=float).copy()


class _Teleop:
    """Haptic teleoperation of a foot: the manipulation mode and the bounded mapping."""

    def __init__(self, node: RobotNode, foot: str = "LF") -> None:
        from pronghorn.haptics import MappingParams
        from pronghorn.planning.manipulation import ManipulationMode, ManipulationParams
        from pronghorn.scenarios.teleop import TeleopLink

        ctx = node.ctx
        self.mode = ManipulationMode(
            ctx.robot,
            ctx.ctrl,
            ctx.kin,
            node.planner.tasks,
            foot,
            ManipulationParams(mask=(True,) * 3 + (False,) * 3),
        )
        self.device = _HapticInput()
        self.link = TeleopLink(self.device, MappingParams(force_scale=0.2), foot=foot, hip=f"{foot}_THIGH")
        self.refusal = ""

    @property
    def active(self) -> bool:
        return self.mode.state != "stand"


class RobotNode:
    """One simulated robot under operator and safety control (see the module docstring)."""

    def __init__(self, cfg: NodeConfig | None = None, clock=None) -> None:
        self.cfg = cfg = cfg or NodeConfig()
        if cfg.mode not in ("semi", "autonomous", "teleop"):
            raise ValueError(f"unknown mode '{cfg.mode}'")
        self.behaviour = _Operated(self)
        params = build_params(self.behaviour, cfg.overrides)
        np.random.seed(cfg.seed)
        self.ctx, self._n_sub = build(self.behaviour, params, cfg.robot, cfg.control_rate)
        self.planner = self.behaviour.planner
        self.planner.request_gait(GAITS["stand"]())  # standing until a velocity is commanded
        self.source = self.behaviour.state_source(self.ctx)
        robot = self.ctx.robot
        self.gate = CommandGate(cfg.gate)
        if cfg.safety.deadline_s == SafetyParams.deadline_s:  # default: the control period
            cfg.safety.deadline_s = 1.0 / cfg.control_rate
        self.safety = SafetyLayer(robot.effort_limit, robot.position_limit, robot.velocity_limit, cfg.safety)
        # the robot's clock: simulated time by default (commands are stamped with it in process);
        # ``pronghorn robot`` paces the simulation to wall time and uses that
        self.clock = clock or (lambda: self.ctx.sim.time)
        self._deadline_stop = cfg.deadline_stop if cfg.deadline_stop is not None else clock is not None
        self.mode = cfg.mode
        self._had_operator = False  # an operator held the lease and has not released it
        self.ignored = 0
        self.warnings: collections.deque[str] = collections.deque(maxlen=8)
        self._queue: collections.deque[tuple[str, bytes]] = collections.deque(maxlen=256)
        self._lock = threading.Lock()
        self._gate_lock = threading.RLock()  # the gate and the mode, between ticks and queries
        self._vel = np.zeros(3)
        self._vel_until = -np.inf
        self._vel_ramped = np.zeros(3)
        self.walk_gait = "static_walk"  # what a velocity command walks with (action gait)
        self._t_moving = -np.inf
        self._tau = np.zeros(len(robot.joint_names))
        self._base_height0 = float(self.planner.params.base_height)
        self._height_now = self._base_height0
        self.ticks = 0
        self.last_tick_s = 0.0
        self.mission = None  # an autonomy.MissionExecutor in autonomous mode
        self.teleop = _Teleop(self)
        self.thermal_max_c = float("nan")  # set by the cameras (pronghorn.sim.cameras)
        self.estimated_q = self.ctx.sim.state()[0]
        # fault injection for the safety tests: torque_scale multiplies the controller's output
        # (a gain bug), stall_s sleeps inside the tick (a stuck computation)
        self.faults = {"torque_scale": 1.0, "stall_s": 0.0}
        self.qp_failures = 0
        self._qp_failed_run = 0
        # observer of every received message, e.g. a recorder: on_received(kind, payload) with kind
        # velocity | mode | action | estop | lease | haptic and the raw bytes, before any check, from
        # the receiving thread; an exception it raises is counted in hook_errors, never propagated
        self.on_received = None
        self.hook_errors = 0

    # ---------------------------------------------------------------- input (any thread)
    def _received(self, kind: str, payload: bytes) -> None:
        hook = self.on_received
        if hook is not None:
            try:
                hook(kind, payload)
            except Exception:  # an observer's failure must never cost a command (an E-stop among them)
                self.hook_errors += 1

    def submit(self, kind: str, payload: bytes) -> None:
        """Queue a received command (CDR bytes) for the next tick."""
        payload = bytes(payload)
        with self._lock:
            self._queue.append((kind, payload))
        self._received(kind, payload)

    def submit_haptic(self, payload: bytes) -> None:
        """Queue a haptic device sample (``pronghorn_msgs/HapticCommand``) for the next tick."""
        payload = bytes(payload)
        with self._lock:
            self._queue.append(("haptic", payload))
        self._received("haptic", payload)

    def lease(self, payload: bytes) -> tuple[bool, str]:
        """Handle a lease request now (the network's query callback): (granted, lease or reason)."""
        payload = bytes(payload)
        self._received("lease", payload)
        try:
            cmd = decode_command("lease", payload)
        except MessageError as err:
            with self._gate_lock:
                self.gate.rejected += 1
                self.gate.last_reason = str(err)
            return False, str(err)
        with self._gate_lock:
            return self.handle(cmd, self.clock())

    # ---------------------------------------------------------------- tick
    def tick(self, tick_s: float | None = None) -> None:
        """One control tick; ``tick_s`` is the last tick's duration for the deadline monitor."""
        t0 = time.perf_counter()
        now = self.clock()
        self._drain(now)
        sim, ctx = self.ctx.sim, self.ctx
        # the operator's keepalives stopped, or its lease expired (a mission runs without one)
        if self.mode != "autonomous" and self._had_operator and not self.gate.heartbeat_fresh(now):
            self.safety.link_lost(now)
        if self.mission is not None and self.mode == "autonomous" and not self.safety.stopped:
            self.mission.step(self, now)
        state = self.safety.phase(now)
        if state in ("stopping", "sitting", "torque_off", "fallen"):
            self._vel_until = -np.inf
            self.planner.request_gait(GAITS["stand"]())
        if state == "sitting":
            self._lower_base()
        elif state in ("rising", "ok") and self.planner.params.base_height < self._base_height0:
            p = self.planner.params  # back up to the standing height (after a reset), 0.1 m/s
            p.base_height = min(self._base_height0, p.base_height + 0.1 / self.ctx.control_rate)
        q, v = self.source.read()
        self.estimated_q = q
        t = sim.time
        if not self._teleop_tick(t, q, v):
            self.behaviour.update(ctx, t, q, v)
        status = ctx.ctrl.compute(q, v)
        # a failed QP runs its fallback torque (this tick's, never a stale one); a run of them
        # stops the robot. Relaxed solves are not counted: the static walk relaxes for seconds
        # on end in normal walking (measured: 2115 ticks in a row), so they would stop it.
        if status.name == "QP_FAILED":
            self.qp_failures += 1
            self._qp_failed_run += 1
            if self._qp_failed_run == MAX_QP_FAILURES and not self.safety.stopped:
                self.safety.trigger_estop(1, now, f"{MAX_QP_FAILURES} failed QPs in a row")
        else:
            self._qp_failed_run = 0
        if self.faults["stall_s"] > 0.0:
            time.sleep(self.faults["stall_s"])
        q_true, v_true = sim.state()
        R = quat_matrix(q[3:7])
        # estimated (a robot has no ground truth): the IMU-driven orientation, and the base's height
        # over its feet from the leg kinematics (the EKF's own height drifts when feet slide)
        feet = [ctx.kin.frame_pose(leg)[0][2] for leg in LEGS]
        self._height_now = float(q[2] - np.mean(feet))
        self.safety.check_fall(now, R, self._height_now)
        tau = self.faults["torque_scale"] * np.asarray(ctx.ctrl.tau)
        tau = self.safety.filter(tau, q_true[7:], v_true[6:])
        self._tau = tau
        self.last_tick_s = time.perf_counter() - t0  # the control tick (the physics is the robot's)
        self.safety.deadline(self.last_tick_s if tick_s is None else tick_s, now, stop=self._deadline_stop)
        sim.apply(tau)
        sim.step(self._n_sub)
        self.behaviour.observe(ctx, sim.time)
        self.ticks += 1

    # ---------------------------------------------------------------- commands
    def _drain(self, now: float) -> None:
        with self._lock:
            items = list(self._queue)
            self._queue.clear()
        with self._gate_lock:
            for kind, payload in items:
                if kind == "haptic":  # only in teleop, under a live lease
                    if self.mode != "teleop" or not self.gate.heartbeat_fresh(now):
                        self.ignored += 1
                    elif why := self.teleop.device.offer(payload):
                        self.gate.rejected += 1
                        self.warnings.append(why)
                    continue
                try:
                    cmd = decode_command(kind, payload)
                except MessageError as err:
                    self.gate.rejected += 1
                    self.gate.last_reason = str(err)
                    self.warnings.append(str(err))
                    continue
                self.handle(cmd, now)

    def handle(self, cmd, now: float) -> tuple[bool, str]:
        """Apply one decoded command (also the in-process API)."""
        if cmd.kind == "lease":
            ok, why = self.gate.lease_request(cmd, now)
            if ok and cmd.op in ("acquire", "takeover"):
                self._had_operator = True
                self.teleop.device.reset()  # a new operator session numbers its samples afresh
                if self.mode == "autonomous" and self.mission is not None:
                    self.mission.pause("operator took the lease")
            if ok and cmd.op == "release":
                self._had_operator = False
                if self.mode == "autonomous" and self.mission is not None:
                    self.mission.resume("operator released the lease")
            if not ok:
                self.warnings.append(why)
            self.last_lease_reply = (ok, why)
            return ok, why
        ok, why = self.gate.admit(cmd, now)
        if not ok:
            self.warnings.append(why)
            return ok, why
        if cmd.kind == "estop":
            if cmd.reset:
                was = self.safety.state
                ok, why = self.safety.reset(now, self.gate.heartbeat_fresh(now))
                if ok and was != "ok":  # rise from where the base is now
                    height = float(np.clip(self._height_now, 0.15, self._base_height0))
                    self.planner.params.base_height = height
            else:
                self.safety.trigger_estop(cmd.category, now, f"from '{cmd.client}'")
            return ok, why
        if cmd.kind == "mode":
            self._switch(cmd.mode)
            return True, ""
        if cmd.kind == "velocity":
            if self.mode != "semi" or self.safety.stopped:
                self.ignored += 1
                return False, f"velocity ignored in mode '{self.mode}' / safety '{self.safety.state}'"
            self._vel = np.asarray(cmd.velocity, dtype=float)
            self._vel_until = cmd.stamp + cmd.expiry_s
            return True, ""
        return self._action(cmd)

    def _action(self, cmd) -> tuple[bool, str]:
        if cmd.name in ("pause", "resume"):
            if self.mission is None:
                self.ignored += 1
                return False, "no mission"
            (self.mission.pause if cmd.name == "pause" else self.mission.resume)(f"by '{cmd.client}'")
            return True, ""
        if self.mode == "teleop":
            self.ignored += 1
            return False, f"{cmd.name} ignored in teleop mode"
        try:
            if cmd.name == "gait":  # the gait to walk with (stand: stay standing)
                gait = make_gait(cmd.argument)
                self.walk_gait = cmd.argument
                sched = self.planner.sched
                if cmd.argument == "stand" or (sched.pending or sched.gait).name != "stand":
                    self.planner.request_gait(gait)
            elif cmd.name == "mu":
                self.planner.set(mu=cmd.value)
            elif cmd.name == "base_height":
                self.planner.set(base_height=cmd.value)
                self._base_height0 = cmd.value
            elif cmd.name == "mission":
                self.start_mission(cmd.argument)
            else:
                self.ignored += 1
                return False, f"action '{cmd.name}' not available yet"
        except (ValueError, OSError) as err:
            self.gate.rejected += 1
            self.warnings.append(str(err))
            return False, str(err)
        return True, ""

    def start_mission(self, name: str) -> None:
        """Load a mission: a name shipped in ``pronghorn/missions`` or a YAML file on the robot.

        It runs while the mode is autonomous (paused otherwise). Raises MissionError/OSError.
        """
        from importlib.resources import files

        from pronghorn.autonomy.mission import MissionExecutor, load_mission

        shipped = files("pronghorn").joinpath("missions", f"{name}.yaml")
        text = shipped.read_text() if shipped.is_file() else Path(name).read_text()
        self.mission = MissionExecutor(load_mission(text))
        if self.mode != "autonomous":
            self.mission.pause(f"mode {self.mode}")

    def _switch(self, mode: str) -> None:
        if mode == self.mode:
            return
        self._vel_until = -np.inf  # the velocity ramps to zero through the planner
        if self.mission is not None and mode == "autonomous":
            self.mission.resume("autonomous")
        elif self.mission is not None:
            self.mission.pause(f"mode {mode}")
        self.mode = mode

    def _teleop_tick(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        """Run the teleoperation mode this tick; False when the planner has the robot."""
        tele = self.teleop
        if self.mode == "teleop" and not tele.active and not self.safety.stopped:
            sched = self.planner.sched
            standing = (
                sched.gait.name == "stand" and sched.pending is None and all(self.planner.stance.values())
            )
            if standing:
                try:
                    tele.mode.start(t, q, v, list(LEGS))
                    tele.refusal = ""
                except ManipulationRefused as why:  # retried each tick; the reason is reported
                    if str(why) != tele.refusal:
                        tele.refusal = str(why)
                        self.warnings.append(tele.refusal)
            else:
                self.planner.request_gait(GAITS["stand"]())
        if not tele.active:
            return False
        if (self.mode != "teleop" or self.safety.stopped) and not tele.mode._stop_requested:
            if tele.mode.state not in ("unshift", "stand"):
                tele.mode.stop()
                tele.link.release()
        tele.mode.update(t, 1.0 / self.ctx.control_rate, q, v)
        if tele.mode.state == "manipulate" and self.mode == "teleop":
            tele.link.step(self.ctx, tele.mode, t, q, 1.0 / self.ctx.control_rate)
        if not tele.active:  # back on four feet: the planner takes over again
            tele.link.mapping = None
            self.planner.request_gait(GAITS["stand"]())
        return True

    def _auto_gait(self, cmd: np.ndarray, now: float) -> None:
        """Walk when a velocity is commanded, stand after ``STAND_AFTER_S`` without one."""
        sched = self.planner.sched
        current = (sched.pending or sched.gait).name
        if np.any(cmd != 0.0):
            self._t_moving = now
            if current == "stand" and self.walk_gait != "stand":
                self.planner.request_gait(make_gait(self.walk_gait))
        elif current != "stand" and now - self._t_moving > STAND_AFTER_S:
            self.planner.request_gait(GAITS["stand"]())

    def _velocity(self, t: float) -> np.ndarray:
        """The base velocity the planner follows now.

        The command (zero once it expired), rate limited to ``ACCEL``/``DECEL`` (a trot commanded
        0.5 m/s from rest in one step fell).
        """
        if self.mode == "autonomous" and self.mission is not None:
            target = np.asarray(self.mission.velocity, dtype=float)
        else:
            target = self._vel if self.clock() <= self._vel_until else np.zeros(3)
        if not self.safety.stopped:
            self._auto_gait(target, self.clock())
        slowing = np.abs(target) < np.abs(self._vel_ramped)
        step = np.where(slowing, DECEL, ACCEL) / self.ctx.control_rate
        self._vel_ramped = self._vel_ramped + np.clip(target - self._vel_ramped, -step, step)
        return self._vel_ramped

    def _lower_base(self) -> None:
        p = self.planner.params
        target = self.safety.params.sit_height_m
        step = 0.15 / self.ctx.control_rate  # 0.15 m/s: down in 1.5 s, then still until torque off
        if p.base_height > target:
            p.base_height = max(target, p.base_height - step)

    # ---------------------------------------------------------------- outputs
    @property
    def tau(self) -> np.ndarray:
        """The torque applied at the last tick."""
        return self._tau

    def status(self) -> dict:
        """What ``state/status`` publishes."""
        q, v = self.ctx.sim.state()
        sched = self.planner.sched
        return dict(
            mode=self.mode,
            gait=(sched.pending or sched.gait).name,
            mu=float(self.ctx.ctrl.mu),
            lease_holder=self.gate.holder,
            estop=self.safety.estop,
            safety=self.safety.state,
            mission=self.mission.name if self.mission else "",
            mission_step=self.mission.step_name if self.mission else "",
            warnings=list(self.warnings),
            accepted=self.gate.accepted,
            rejected=self.gate.rejected,
            ignored=self.ignored,
            base_position=q[0:3].copy(),
            base_velocity=(quat_matrix(q[3:7]) @ v[0:3]).copy(),
            max_torque=float(np.abs(self._tau).max()),
            deadline_misses=self.safety.deadline_misses,
            teleop=self.teleop.mode.state,
            foot_force=self.teleop.mode.force_estimate(),
            thermal_max_c=self.thermal_max_c,
        )
