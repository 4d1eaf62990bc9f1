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

import numpy as np

from pronghorn.comm.authority import CommandGate, GateParams
from pronghorn.comm.messages import MessageError, decode_command
from pronghorn.haptics.network import accept_sample
from pronghorn.planning.footstep import VelocityLimits
from pronghorn.planning.gait import GAITS
from pronghorn.planning.manipulation import ManipulationRefused
from pronghorn.runner import build, build_params
from pronghorn.safety import SafetyLayer, SafetyParams
from pronghorn.scenarios.base import Context, min_jerk, quat_matrix
from pronghorn.scenarios.walk import LEGS, Trot, Walk

__all__ = ["RobotNode", "NodeConfig"]

ACCEL = np.array([0.5, 0.5, 1.0])  # base acceleration limit of the commands [m/s², m/s², rad/s²]
# the command and its ramp at zero this long: stand, at the gait's next four-feet phase. A trot in
# place sways the base (0.05-0.1 m/s): the watchdog settled in 0.86-0.91 s (seeds 0-9) with 0.05 s,
# 1.22-1.3 s with 0.2 s, 1.5-1.8 s with 1.0 s after the unramped command. A static walk keeps
# stepping for 1 s, which brings the feet back under the base (standing at once left them where
# the walk stopped, and the operator's three-legged press on the course missed the button).
STAND_AFTER_S = {"trot": 0.05, "static_walk": 1.0}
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
    world: str = "flat"  # flat | orca (the industrial course, ``pronghorn.scenarios.orca``)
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

    def __init__(self, node: RobotNode, world: str = "flat") -> None:
        self.node = node
        self._gait = ""
        self.world = None
        if world == "orca":
            from pronghorn.scenarios.orca import Course

            self.world = Course()
        elif world != "flat":
            raise ValueError(f"unknown world '{world}' (valid: flat, orca)")

    def default_params(self):
        d = super().default_params()
        if self.world is not None:
            d.update(self.world.default_params())
        return d

    def scene(self, params):
        return self.world.scene(params) if self.world is not None else super().scene(params)

    def duration(self, params):
        return 3600.0

    def estimator_contacts(self) -> list[bool]:
        """The feet the EKF may trust: those of whichever mode moves the legs now."""
        node = self.node
        if node.prone.active:
            return node.prone.mode.estimator_contacts()
        if node.teleop.active:
            return node.teleop.mode.estimator_contacts()
        return self.planner.estimator_contacts()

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


class _Prone:
    """Lying on the prongs: lie down, push strokes with both fore legs, stand up (``ProneMode``)."""

    def __init__(self, node: RobotNode) -> None:
        from pronghorn.planning.prone import ProneMode

        ctx = node.ctx
        self.mode = ProneMode(ctx.robot, ctx.ctrl, ctx.kin, node.planner.tasks)
        self.strokes_left = 0
        self.stand_after = False  # stand up once the strokes are done
        self._stroke = None
        self.pending = False  # lie down once standing still
        self.strokes_done = 0
        self.refusal = ""
        self.failed = ""  # why the last request ended without its strokes
        self._lay = False

    @property
    def active(self) -> bool:
        return self.mode.state != "stand"

    def request(self, strokes: int, stand_after: bool) -> None:
        """Lie down (when standing still), push ``strokes`` times, then stand up if asked."""
        self.pending = not self.active
        self.strokes_left += strokes
        self.stand_after = stand_after

    def update(self, node: RobotNode, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        """Run the prone mode this tick; False when the planner has the robot."""
        from pronghorn.planning.prone import ProneRefused, PushStroke

        if self.pending and not self.active:
            if node.safety.stopped:
                self.pending = False
            elif node._standing(v):
                try:
                    self.mode.lie_down(t, q, v, list(LEGS))
                    self.pending, self.refusal, self.failed, self._lay = False, "", "", False
                except ProneRefused as why:  # retried each tick; the reason is reported
                    node._refused(self, why)
            else:
                node.planner.request_gait(GAITS["stand"]())
        if not self.active:
            return False
        mode = self.mode
        mode.update(t, 1.0 / node.ctx.control_rate, q, v)
        self._lay = self._lay or mode.state == "prone"
        if mode.state == "rise" and not self._lay and self.strokes_left:
            self.failed, self.strokes_left = "the prongs never touched the ground: stood up again", 0
        if mode.state == "prone":
            if node.safety.stopped:
                self.strokes_left, self._stroke, self.stand_after = 0, None, True
            if self._stroke is not None or self.strokes_left > 0:
                self._stroke = self._stroke or PushStroke(mode)
                if self._stroke.step(t):
                    self._stroke, self.strokes_left = None, self.strokes_left - 1
                    self.strokes_done += 1
            elif self.stand_after:
                mode.stand_up()
                self.stand_after = False
        if not self.active:  # standing again: the planner takes over
            node.planner.request_gait(GAITS["stand"]())
        return True


class _Unfold:
    """Back onto the feet after the torque was off: the joints to the sit posture, in joint space.

    Limp, the robot slumps onto its prongs and knees with its feet in the air (measured after a
    category 1 sit: pitched 0.25 rad, resting on six points, none of them a foot), where the
    whole-body controller's four stance feet are not. A joint PD on a min-jerk reference folds the
    legs back under the body to the posture it sat with; the planner then starts again from
    where the feet are, and the base rises from there.
    """

    KP, KD = 200.0, 5.0  # [N m/rad], [N m s/rad]
    MOVE_S, HOLD_S = 1.0, 0.3

    def __init__(self, t0: float, q_from: np.ndarray, q_to: np.ndarray) -> None:
        self.t0, self.q_from, self.q_to = t0, np.array(q_from, dtype=float), np.array(q_to, dtype=float)

    def torque(self, t: float, qj: np.ndarray, vj: np.ndarray) -> np.ndarray:
        s, ds, _ = min_jerk(t, self.t0, self.t0 + self.MOVE_S)
        ref = self.q_from + s * (self.q_to - self.q_from)
        vref = ds * (self.q_to - self.q_from)
        return self.KP * (ref - qj) + self.KD * (vref - vj)

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.MOVE_S + self.HOLD_S


class _Press:
    """Press a target seen by the cameras (a marker) with the LF foot, on three legs.

    The foot goes on straight min-jerk lines: to 5 cm in front of the target, in along the
    target's axis ``depth`` beyond its face, holds until the eq. 12 force along the axis has been
    over ``force_n`` for 0.2 s (or ``hold_s``), and back the same way; then the foot is put down.
    """

    RADIUS = 0.03  # the foot sphere [m]

    def __init__(self, node: RobotNode, marker: str, depth: float = 0.04, force_n: float = 15.0) -> None:
        self.node, self.marker, self.depth, self.force_n = node, marker, depth, force_n
        self.state = "waiting"  # waiting | lifting | pressing | returning | done | failed
        self.pressed = False
        self.peak_force_n = 0.0
        self.reason = ""
        self._t_still = None
        self._plan = None

    @property
    def mode(self):
        return self.node.teleop.mode

    def update(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        """Run the press this tick; False when the planner has the robot."""
        node, mode = self.node, self.mode
        if self.state == "waiting":
            if node.safety.stopped:
                self.state, self.reason = "failed", "stopped"
                return False
            if not node._standing(v):
                node.planner.request_gait(GAITS["stand"]())
                self._t_still = None
                return False
            self._t_still = t if self._t_still is None else self._t_still
            if t - self._t_still < 0.8:  # settle on four feet first
                return False
            try:
                mode.start(t, q, v, list(LEGS))
                self.state = "lifting"
            except ManipulationRefused as why:
                self.reason = str(why)
                return False
        if self.state in ("done", "failed"):
            return False
        mode.update(t, 1.0 / node.ctx.control_rate, q, v)
        if node.safety.stopped and not mode._stop_requested:
            mode.stop()
        if mode.state == "manipulate" and self.state == "lifting":
            self._plan = self._make_plan(t)
            if self._plan is None:
                self.state, self.reason = "returning", f"marker '{self.marker}' not in view"
                mode.stop()
            else:
                self.state = "pressing"
        if mode.state == "manipulate" and self.state == "pressing":
            self._follow(t)
        if mode.state == "stand" and self.state in ("pressing", "returning", "lifting"):
            self.state = "done" if self.pressed else "failed"
            self.reason = self.reason or ("" if self.pressed else "no press force felt")
            node.planner.request_gait(GAITS["stand"]())
        return True

    def _make_plan(self, t: float):
        seen = self.node.perceive(self.marker)
        if seen is None:
            return None
        face, axis = seen
        touch = face - axis * self.RADIUS  # the sphere's centre touching the target's face
        start = self.mode.target_p.copy()
        front = touch - axis * 0.05
        press = touch + axis * self.depth
        return dict(
            phase="in",
            t0=t,
            axis=axis,
            press=press,
            over=None,
            legs={
                "in": [(2.0, start, front), (0.3, front, front), (1.5, front, press)],
                "back": [(1.2, press, front), (0.3, front, front), (2.0, front, start), (0.3, start, start)],
            },
        )

    def _follow(self, t: float) -> None:
        plan, mode = self._plan, self.mode
        # eq. 12 is the force on the foot: the target pushes back against the axis
        raw = -float(np.dot(mode.force_estimate(), plan["axis"]))
        # eq. 12 is noisy sample by sample (the estop scenario measured 50-70 % at the press):
        # the press is judged on the estimate low-passed over 0.1 s
        plan["f"] = f = plan.get("f", 0.0) + (raw - plan.get("f", 0.0)) / (0.1 * self.node.ctx.control_rate)
        self.peak_force_n = max(self.peak_force_n, f)
        s = t - plan["t0"]
        if plan["phase"] == "hold":  # held in until the force says it is pressed (or hold_s)
            target = plan["press"]
            if f >= self.force_n:
                plan["over"] = t if plan["over"] is None else plan["over"]
                self.pressed = self.pressed or t - plan["over"] >= 0.2
            else:
                plan["over"] = None
            if self.pressed or s >= 2.5:
                plan["phase"], plan["t0"] = "back", t
        else:
            target, finished = _along(plan["legs"][plan["phase"]], s)
            if finished and plan["phase"] == "in":
                plan["phase"], plan["t0"] = "hold", t
            elif finished:
                mode.stop()
                self.state = "returning"
        try:
            mode.set_target(target, mode.target_R)
        except ValueError as why:
            self.reason = str(why)
            mode.stop()
            self.state = "returning"


def _along(legs, s: float) -> tuple[np.ndarray, bool]:
    """The point at time s along min-jerk straight lines [(duration, from, to), ...]; and if past them."""
    for duration, a, b in legs:
        if s <= duration:
            x, _, _ = min_jerk(s, 0.0, duration)
            return a + x * (b - a), False
        s -= duration
    return legs[-1][2], True


class RobotNode:
    """One simulated robot under operator and safety control (see the module docstring)."""

    def __init__(self, cfg: NodeConfig | None = None, clock=None) -> None:
        self.cfg = cfg = cfg or NodeConfig()
        if cfg.mode not in ("semi", "autonomous", "teleop"):
            raise ValueError(f"unknown mode '{cfg.mode}'")
        self.behaviour = _Operated(self, cfg.world)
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
        self.prone = _Prone(self)
        self.press: _Press | None = None  # an autonomous press (action or mission step)
        self._watched = False  # a console has held the lease or watched: its link can be lost
        self._rng = np.random.default_rng(cfg.seed + 7)
        self.thermal_max_c = float("nan")  # set by the cameras (pronghorn.sim.cameras)
        self.thermal_stamp = -np.inf  # ... at this time (the node's clock)
        self._inspector = None  # cameras rendered on demand when no camera thread runs
        self.estimated_q = self.ctx.sim.state()[0]
        self._sit_joints = self.behaviour.q0[7:].copy()  # the posture of the last sit (stand: none yet)
        self._unfold: _Unfold | None = None
        self._last_state = "ok"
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
        # called with the simulated time after each tick (e.g. the course's stage tracker); its
        # exceptions are counted in hook_errors, never propagated
        self.after_tick = None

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
        # a mission that a console watched: its policy says whether it goes on without one
        running = self.mission is not None and self.mission.state == "running"
        if self.mode == "autonomous" and running and self._watched and not self.gate.operator_present(now):
            self.mission.link_lost(self, now)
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
        if state == "sitting":
            self._sit_joints = q[7:].copy()
        if state == "rising" and self._last_state in ("torque_off", "fallen"):
            self._unfold = _Unfold(now, q[7:], self._sit_joints)  # reset after the torque was off
        elif state not in ("rising", "ok"):
            self._unfold = None
        self._last_state = state
        unfold_tau = self._unfold_tick(now, q, v)
        if unfold_tau is None:
            by_mode = self.prone.update(self, t, q, v) or self._press_tick(t, q, v)
            if not (by_mode or self._teleop_tick(t, q, v)):
                self.behaviour.update(ctx, t, q, v)
            status = ctx.ctrl.compute(q, v)
        # a failed QP runs its fallback torque (this tick's, never a stale one); a run of them
        # stops the robot. Relaxed solves are not counted: the static walk relaxes for seconds
        # on end in normal walking (measured: 2115 ticks in a row), so they would stop it.
        if unfold_tau is None and status.name == "QP_FAILED":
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
        self._height_now = self._height_over(q, v, self._support())
        self.safety.check_fall(now, R, self._height_now)
        tau = self.faults["torque_scale"] * (np.asarray(ctx.ctrl.tau) if unfold_tau is None else unfold_tau)
        tau = self.safety.filter(tau, q_true[7:], v_true[6:])
        self._tau = tau
        self.last_tick_s = time.perf_counter() - t0  # the control tick (the physics is the robot's)
        self.safety.deadline(self.last_tick_s if tick_s is None else tick_s, now, stop=self._deadline_stop)
        sim.apply(tau)
        sim.step(self._n_sub)
        self.behaviour.observe(ctx, sim.time)
        self.ticks += 1
        if self.after_tick is not None:
            try:
                self.after_tick(sim.time)
            except Exception:
                self.hook_errors += 1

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
            self._watched = self._watched or ok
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
            elif cmd.name == "lie_down":
                self.prone.request(0, stand_after=False)
            elif cmd.name == "stand_up":
                self.prone.stand_after = True
            elif cmd.name == "push":  # lie down if needed, push with both fore legs, stay down
                self.prone.request(max(1, int(round(cmd.value))), stand_after=False)
            elif cmd.name == "press":  # the target at a marker the cameras see
                self.start_press(cmd.argument or "estop_button")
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
        from pronghorn.autonomy.mission import mission_text

        self.load_mission(mission_text(name))

    def load_mission(self, text: str) -> None:
        """Load a mission from its YAML text (MissionError when it is not valid)."""
        from pronghorn.autonomy.mission import MissionExecutor, load_mission

        self.mission = MissionExecutor(load_mission(text))
        if self.mode != "autonomous":
            self.mission.pause(f"mode {self.mode}")

    def start_press(self, marker: str, depth: float = 0.04) -> _Press:
        """Press the target at ``marker`` with the LF foot (ValueError when busy or unknown)."""
        if self.prone.active or self.teleop.active:
            raise ValueError("busy: prone or manipulating already")
        if marker not in self.markers():
            raise ValueError(
                f"unknown marker '{marker}' (in this world: {', '.join(self.markers()) or 'none'})"
            )
        self.press = _Press(self, marker, depth)
        return self.press

    def markers(self) -> list[str]:
        """The targets a (simulated) marker detector can find in this world."""
        w = self.behaviour.world
        return list(w.markers) if w is not None else []

    def perceive(self, marker: str, max_range_m: float = 6.0, noise_m: float = 0.002):
        """A marker's face point and axis in the estimated world frame, as the cameras would see it.

        Simulated perception: the marker's true pose relative to the true base, with Gaussian
        position noise (``noise_m`` plus 0.5 % of the range), put into the estimated frame (a
        robot knows its targets relative to itself, not in the world). None when it is behind
        the robot or out of range.
        """
        sim = self.ctx.sim
        m, d = sim.model, sim.data
        body = m.body(marker).id
        q_true, _ = sim.state()
        R_true = quat_matrix(q_true[3:7])
        R_body = d.xmat[body].reshape(3, 3)
        face_W = d.xpos[body] + R_body @ np.asarray(self.behaviour.world.marker_face(marker))
        rel = R_true.T @ (face_W - q_true[0:3])
        if rel[0] <= 0.0 or np.linalg.norm(rel) > max_range_m:
            return None
        rel = rel + self._rng.normal(0.0, noise_m + 0.005 * float(np.linalg.norm(rel)), 3)
        q = self.estimated_q
        R_est = quat_matrix(q[3:7])
        axis = R_est @ (R_true.T @ (R_body @ np.array([1.0, 0.0, 0.0])))
        return q[0:3] + R_est @ rel, axis / np.linalg.norm(axis)

    def camera_params(self):
        """The cameras' settings for this world (its hot component's temperature)."""
        from pronghorn.sim.cameras import CameraParams

        w = self.behaviour.world
        return w.camera_params(self.ctx.params) if w is not None else CameraParams()

    def thermal_reading(self) -> float:
        """The thermal image's maximum now [°C]: the camera thread's (≤ 1 s old), else rendered here.

        Without a camera thread (a run on simulated time) one frame is rendered in the calling
        tick: an inspection pauses the robot standing, so its tick's duration does not matter.
        """
        if self.clock() - self.thermal_stamp <= 1.0:
            return self.thermal_max_c
        try:
            if self._inspector is None:
                from pronghorn.sim.cameras import Cameras

                self._inspector = Cameras(self.ctx.sim, self.camera_params(), seed=self.cfg.seed)
            _, _, temp = self._inspector.render(self.ctx.sim.data.qpos)
        except Exception as err:  # no OpenGL here: the inspection fails with the reason
            self.warnings.append(f"thermal camera: {err}")
            return float("nan")
        self.thermal_max_c, self.thermal_stamp = float(np.max(temp)), self.clock()
        return self.thermal_max_c

    def _support(self) -> list[str]:
        """The contact points the robot stands (or lies) on now: the fall check's ground."""
        if self.prone.active:
            return list(self.prone.mode.contacts)
        if self.teleop.active:
            return list(self.teleop.mode.feet_down())
        down = [leg for leg in LEGS if self.planner.stance[leg]]
        return down or list(LEGS)

    def _standing(self, v: np.ndarray | None = None) -> bool:
        """On four feet in the stand gait (and, given the velocity v, with the base still)."""
        sched = self.planner.sched
        still = v is None or float(np.linalg.norm(v[0:3])) < 0.05
        return (
            sched.gait.name == "stand"
            and sched.pending is None
            and all(self.planner.stance.values())
            and still
        )

    def _refused(self, owner, why: Exception) -> None:
        """A mode's start was refused: report the reason once (the start is retried each tick)."""
        if str(why) != owner.refusal:
            owner.refusal = str(why)
            self.warnings.append(owner.refusal)

    def _press_tick(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        press = self.press
        if press is None or press.state in ("done", "failed"):
            return False
        if self.mode == "teleop" and press.state == "waiting":
            press.state, press.reason = "failed", "cancelled: teleop"
            return False
        return press.update(t, q, v)

    def _switch(self, mode: str) -> None:
        if mode == self.mode:
            return
        self._vel_until = -np.inf  # the velocity ramps to zero through the planner
        if self.press is not None and self.press.state not in ("waiting", "done", "failed"):
            self.press.mode.stop()  # the foot goes back down; the new mode starts from a stand
        if self.mission is not None and mode == "autonomous":
            self.mission.resume("autonomous")
        elif self.mission is not None:
            self.mission.pause(f"mode {mode}")
        self.mode = mode

    def _teleop_tick(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        """Run the teleoperation mode this tick; False when the planner has the robot."""
        tele = self.teleop
        if self.mode == "teleop" and not tele.active and not self.safety.stopped:
            if self._standing():
                try:
                    tele.mode.start(t, q, v, list(LEGS))
                    tele.refusal = ""
                except ManipulationRefused as why:  # retried each tick; the reason is reported
                    self._refused(tele, why)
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

    def _auto_gait(self, cmd: np.ndarray, moving: np.ndarray, now: float) -> None:
        """Walk when a velocity is commanded, stand once idle.

        Idle: neither ``cmd`` nor the ramped command the planner follows (``moving``) has been
        non-zero for ``STAND_AFTER_S``.
        """
        sched = self.planner.sched
        current = (sched.pending or sched.gait).name
        if np.any(cmd != 0.0) or np.any(moving != 0.0):
            self._t_moving = now
        if np.any(cmd != 0.0):
            if current == "stand" and self.walk_gait != "stand":
                self.planner.request_gait(make_gait(self.walk_gait))
        elif current != "stand" and now - self._t_moving > STAND_AFTER_S.get(current, 1.0):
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
        slowing = np.abs(target) < np.abs(self._vel_ramped)
        step = np.where(slowing, DECEL, ACCEL) / self.ctx.control_rate
        ramped = self._vel_ramped + np.clip(target - self._vel_ramped, -step, step)
        if not self.safety.stopped:
            self._auto_gait(target, ramped, self.clock())
        self._vel_ramped = ramped
        return self._vel_ramped

    def _unfold_tick(self, now: float, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """The joint torque of a stand-up in progress (``_Unfold``), or None: the controller's."""
        if self._unfold is None:
            return None
        if not self._unfold.done(now):
            return self._unfold.torque(now, q[7:], v[6:])
        self._unfold = None  # the feet are under the body: the planner starts from there
        self.planner.reanchor(q)
        p = self.planner.params
        p.base_height = float(np.clip(self._height_over(q, v, LEGS), 0.25, self._base_height0))
        return None

    def _height_over(self, q: np.ndarray, v: np.ndarray, points) -> float:
        """The base's height over the mean of these contact points, by the leg kinematics at (q, v).

        Computed here: while walking nothing else updates these kinematics (the feet stood where
        the robot started, and on the course's 0.5 m platform a body on the ground read 1 m high).
        """
        kin = self.ctx.kin
        kin.compute_motion(q, v)
        return float(q[2] - np.mean([kin.frame_pose(name)[0][2] for name in points]))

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
