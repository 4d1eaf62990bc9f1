"""``RobotNode``: the robot program, one ``ControlLoop`` under operator and safety control.

The node sees its robot only through a ``RobotIO`` (``SimIO`` in process, ``RemoteIO`` to a
``pronghorn plant`` process, or a hardware driver) and its perception ports; it never reads a
simulator. It takes operator commands from any thread (``submit``: the Zenoh callbacks of
``pronghorn.robot.server``), decodes and gates them in its tick, and each tick runs the loop:
read → estimate (the legged EKF) → arbitrate (commands, the operator link, the mission, the stop
sequence) and plan (the active mode: unfold, prone, press, teleop, or walking) → control → the
node's checks (solver failures, falls) → safety → write.

Modes (``pronghorn_msgs/ModeCommand``): ``semi`` (the operator gives the base velocity, gait, μ,
base height), ``autonomous`` (the mission executor gives them; an operator's ``pause``/takeover
preempts it) and ``teleop`` (a foot under haptic control). Inputs that do not belong to the
current mode are ignored and counted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pronghorn import _core
from pronghorn.autonomy.mission import MissionExecutor, load_mission, mission_text
from pronghorn.comm.authority import CommandGate, GateParams
from pronghorn.control import CONTROLLER_DEFAULTS, controller_from_params, core_model, standing_on_ground
from pronghorn.estimation.state import EkfEstimator
from pronghorn.geometry import quat_matrix
from pronghorn.model.description import DEFAULT_ROBOT, RobotDescription, load_robot
from pronghorn.model.scaling import Similarity
from pronghorn.modes.body import Body
from pronghorn.modes.press import Press
from pronghorn.modes.prone import Prone
from pronghorn.modes.teleop import Teleop
from pronghorn.modes.unfold import Unfold
from pronghorn.modes.walking import Walking, make_planner
from pronghorn.params import Params
from pronghorn.perception.ports import Perception
from pronghorn.perception.vision import Vision
from pronghorn.robot.commands import CommandHandler
from pronghorn.robot.loop import ControlLoop
from pronghorn.robot_io import RobotIO, SensorFrame
from pronghorn.safety import SafetyLayer, SafetyParams

__all__ = ["RobotNode", "NodeConfig", "start_pose"]

PERCEPTION_DEFAULTS = {
    "simulated": False,  # the plant's truth-plus-noise detector instead of the camera (speed experiments)
    "rate_hz": 2.0,  # the cameras' frame rate while a step needs them [Hz]
}
MAX_QP_FAILURES = 20  # consecutive failed QPs (50 ms at 400 Hz): a category 1 stop


@dataclass
class NodeConfig:
    """The robot program's settings."""

    robot: str = DEFAULT_ROBOT
    control_rate: float = 400.0
    seed: int = 0
    overrides: list[tuple[str, str]] = field(default_factory=list)  # controller.* parameters
    gate: GateParams = field(default_factory=GateParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    mode: str = "semi"
    # accept geometry_msgs/Twist on /cmd_vel (``CommandHandler._cmd_vel``: a lease client of its own)
    cmd_vel: bool = False
    # whether repeated deadline misses stop the robot; None: only when the robot runs on without
    # the program, i.e. the node is on wall time (a clock is given) and its io is not lockstep (a
    # real robot, a free-running plant). A plant the program steps (the simulation in process, a
    # lockstep plant process) waits for each command, so a late tick delays the robot's time with
    # it and cannot harm it: the misses are counted only (measured: on this shared 2-core machine
    # the host stole the CPU in 10-60 ms bursts, and 8 misses in a row sat the robot down
    # mid-course in 2 of 3 operator-driven runs under the full test suite)
    deadline_stop: bool | None = None


def start_pose(robot: RobotDescription, kin, frame: SensorFrame) -> tuple[np.ndarray, np.ndarray]:
    """The odometry's origin from the first sensor frame: standing on level ground at x = y = 0.

    The base height is the feet's depth below it by the leg kinematics (feet on z = 0); the
    orientation is the IMU's where it gives one, else level.
    """
    quat = frame.quat if frame.quat is not None else (0.0, 0.0, 0.0, 1.0)
    return standing_on_ground(robot, kin, frame.q_j, quat)


class RobotNode(CommandHandler):
    """The robot program on one robot (see the module docstring).

    Args:
        cfg: Settings.
        io: The robot.
        perception: Marker detector and thermal camera (``Perception()``: none).
        clock: The robot's clock [s]; default: the sensor frames' stamps (simulated time).
    """

    def __init__(self, cfg: NodeConfig | None, io: RobotIO, perception: Perception | None = None, clock=None):
        self.cfg = cfg = cfg or NodeConfig()
        if cfg.mode not in ("semi", "autonomous", "teleop"):
            raise ValueError(f"unknown mode '{cfg.mode}'")
        self.robot = robot = load_robot(cfg.robot)
        self.params = Params(
            {"controller": dict(CONTROLLER_DEFAULTS), "perception": dict(PERCEPTION_DEFAULTS)}
        )
        for key, value in cfg.overrides:
            self.params.set(key, value)
        ctrl = controller_from_params(robot, cfg.control_rate, self.params)
        kin = _core.Kinematics(core_model(robot))
        if cfg.safety.deadline_s == SafetyParams.deadline_s:  # default: the control period
            cfg.safety.deadline_s = 1.0 / cfg.control_rate
        safety = SafetyLayer(robot.effort_limit, robot.position_limit, robot.velocity_limit, cfg.safety)
        frame = io.read()
        if frame is None:
            raise RuntimeError("no sensor frame from the robot: is the plant running?")
        q0, v0 = start_pose(robot, kin, frame)
        estimator = EkfEstimator(robot, cfg.control_rate)
        estimator.reset(q0, v0)
        p = self.params
        base_gains = (
            np.array([p["controller.base_kp"]] * 3 + [p["controller.base_rot_kp"]] * 3),
            np.array([p["controller.base_kd"]] * 3 + [p["controller.base_rot_kd"]] * 3),
        )
        planner = make_planner(robot, ctrl, kin, q0, base_gains)
        self.body = body = Body(robot, ctrl, kin, planner, safety, cfg.control_rate)
        self.safety, self.planner, self.warnings = safety, planner, body.warnings
        self.walking, self.teleop, self.prone = Walking(body), Teleop(body), Prone(body)
        self.press: Press | None = None  # an autonomous press (action or mission step)
        rate = self.params["perception.rate_hz"]
        if not (0.0 < rate <= 30.0):
            raise ValueError(f"perception.rate_hz must be in (0, 30] Hz, got {rate}")
        self.perception = perception = perception or Perception()
        simulated = perception.markers if self.params["perception.simulated"] else None
        if self.params["perception.simulated"] and simulated is None:
            raise ValueError("perception.simulated: this robot has no simulated marker detector")
        self.vision = Vision(robot, dict(perception.registry or {}), simulated)
        self.loop = ControlLoop(io, estimator, ctrl, safety, self, cfg.control_rate, clock=clock)
        self.loop.q, self.loop.v = q0, v0
        self.loop.first_frame = frame  # the first tick acts on it: no frame is read twice
        # the robot's clock: the frames' stamps (simulated time) unless a clock is given
        self.clock = clock or (lambda: self.loop.frame.stamp if self.loop.frame is not None else frame.stamp)
        self._deadline_stop = cfg.deadline_stop
        if self._deadline_stop is None:
            self._deadline_stop = clock is not None and not getattr(io, "lockstep", False)
        self.mode = cfg.mode
        self.mission: MissionExecutor | None = None
        self.gate = CommandGate(cfg.gate)
        self._init_commands()
        self.cmd_vel_enabled = bool(cfg.cmd_vel)
        self._base_height0 = float(planner.params.base_height)
        self._height_now = self._base_height0
        self._sit_joints = q0[7:].copy()  # the posture of the last sit (stand: the start's)
        self._unfold: Unfold | None = None
        self._unfolding = False
        self._last_state = "ok"
        self.thermal_max_c = float("nan")  # set by a camera feed (``RobotServer``)
        self.thermal_stamp = -np.inf  # ... at this time (the node's clock)
        # fault injection for the safety tests: torque_scale multiplies the controller's output
        # (a gain bug), stall_s sleeps inside the tick (a stuck computation)
        self.faults = {"torque_scale": 1.0, "stall_s": 0.0}
        self.qp_failures = 0
        self.qp_failure_log: list[str] = []  # the first few failures: when, and what was running
        self._qp_failed_run = 0
        self.ticks = 0
        # called with the node's clock after each tick (e.g. the course's stage tracker); its
        # exceptions are counted in hook_errors, never propagated
        self.after_tick = None

    # ---------------------------------------------------------------- the tick
    @property
    def ctrl(self):
        """The whole-body controller."""
        return self.body.ctrl

    @property
    def estimated_q(self) -> np.ndarray:
        """The estimated configuration at the last tick."""
        return self.loop.q

    def estimated_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimated (q, v) at the last tick."""
        return self.loop.q, self.loop.v

    @property
    def tau(self) -> np.ndarray:
        """The torque sent at the last tick."""
        return self.loop.tau if len(self.loop.tau) else np.zeros(len(self.robot.joint_names))

    @property
    def last_tick_s(self) -> float:
        """The last control tick's duration (estimate to safety) [s]."""
        return self.loop.last_tick_s

    def tick(self, tick_s: float | None = None) -> None:
        """One control tick; ``tick_s`` is the last tick's duration for the deadline monitor."""
        self.loop.tick()
        self.vision.update(self.loop.frame, self.loop.q, self.loop.io)
        now = self.clock()
        self.safety.deadline(self.last_tick_s if tick_s is None else tick_s, now, stop=self._deadline_stop)
        self.ticks += 1
        if self.after_tick is not None:
            try:
                self.after_tick(now)
            except Exception:
                self.hook_errors += 1

    def estimator_contacts(self) -> list[bool]:
        """The feet the EKF may trust: those of whichever mode moves the legs now."""
        if self.prone.active:
            return self.prone.mode.estimator_contacts()
        if self.teleop.active:
            return self.teleop.mode.estimator_contacts()
        return self.planner.estimator_contacts()

    def plan(self, now: float, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """Arbitrate (commands, link, mission, stop sequence), then the active mode plans."""
        self._drain(now)
        self._arbitrate(now)
        state = self.safety.phase(now)
        self._follow_stop(state)
        if state == "sitting":
            self._sit_joints = q[7:].copy()
        if state == "rising" and self._last_state in ("torque_off", "fallen"):
            self._unfold = Unfold(now, q[7:], self._sit_joints)  # reset after the torque was off
        elif state not in ("rising", "ok"):
            self._unfold = None
        self._last_state = state
        tau = self._unfold_tick(now, q, v)
        self._unfolding = tau is not None
        if tau is not None:
            return tau
        if self.prone.update(t, q, v) or self._press_tick(t, q, v):
            return None
        if not self.teleop.update(t, q, v, wanted=self.mode == "teleop", frame=self.loop.frame):
            self.walking.update(now, t, q, v, self._velocity_target(now), self.safety.stopped)
        return None

    def supervise(self, now: float, q: np.ndarray, v: np.ndarray, status, tau: np.ndarray) -> np.ndarray:
        """Solver failures (a run of them stops the robot), the fall check and injected faults."""
        # a failed QP runs its fallback torque (this tick's, never a stale one). Relaxed solves
        # are not counted: the static walk relaxes for seconds on end in normal walking
        # (measured: 2115 ticks in a row), so they would stop it.
        if not self._unfolding and status is not None and status.name == "QP_FAILED":
            self.qp_failures += 1
            self._qp_failed_run += 1
            if len(self.qp_failure_log) < 20:
                self.qp_failure_log.append(f"{now:.3f}: {self._doing()}")
            if self._qp_failed_run == MAX_QP_FAILURES and not self.safety.stopped:
                self.safety.trigger_estop(1, now, f"{MAX_QP_FAILURES} failed QPs in a row")
        else:
            self._qp_failed_run = 0
        if self.faults["stall_s"] > 0.0:
            time.sleep(self.faults["stall_s"])
        # estimated (a robot has no ground truth): the IMU-driven orientation, and the base's height
        # over its feet from the leg kinematics (the EKF's own height drifts when feet slide)
        self._height_now = self.body.height_over(q, v, self._support())
        self.safety.check_fall(now, quat_matrix(q[3:7]), self._height_now)
        scale = self.faults["torque_scale"]
        return tau if scale == 1.0 else scale * np.asarray(tau)

    def _arbitrate(self, now: float) -> None:
        # the operator's keepalives stopped, or its lease expired (a mission runs without one)
        if self.mode != "autonomous" and self._had_operator and not self.gate.heartbeat_fresh(now):
            self.safety.link_lost(now)
        # a mission that a console watched: its policy says whether it goes on without one
        running = self.mission is not None and self.mission.state == "running"
        if self.mode == "autonomous" and running and self._watched and not self.gate.operator_present(now):
            self.mission.link_lost(self, now)
        if self.mission is not None and self.mode == "autonomous" and not self.safety.stopped:
            self.mission.step(self, now)

    def _follow_stop(self, state: str) -> None:
        """The planner's part of the stop sequence: stand, lower the base, rise after a reset."""
        p = self.planner.params
        if state in ("stopping", "sitting", "torque_off", "fallen"):
            self._vel_until = -np.inf
            self.body.stand()
        if state == "sitting":  # 0.15 m/s: down in 1.5 s, then still until torque off
            p.base_height = max(self.safety.params.sit_height_m, p.base_height - 0.15 / self.cfg.control_rate)
        elif state in ("rising", "ok") and p.base_height < self._base_height0:
            p.base_height = min(self._base_height0, p.base_height + 0.1 / self.cfg.control_rate)

    def _unfold_tick(self, now: float, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """The joint torque of a stand-up in progress (``Unfold``), or None: the controller's."""
        if self._unfold is None:
            return None
        if not self._unfold.done(now):
            return self._unfold.torque(now, q[7:], v[6:])
        self._unfold = None  # the feet are under the body: the planner starts from there
        self.planner.reanchor(q)
        height = self.body.height_over(q, v, self.body.legs)
        lowest = Similarity.of(self.body.robot).scale("length", 0.25)  # the reference robot's 0.25 m
        self.planner.params.base_height = float(np.clip(height, lowest, self._base_height0))
        return None

    def _press_tick(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        press = self.press
        if press is None or press.finished:
            return False
        if self.mode == "teleop" and press.state == "waiting":
            press.cancel("cancelled: teleop")
            return False
        return press.update(t, q, v)

    def _doing(self) -> str:
        """What the controller runs now, in words (for the QP failure log)."""
        if self.prone.active:
            return "prone"
        if self.teleop.active:
            return f"teleop {self.teleop.mode.state}"
        swing = [leg for leg in self.body.legs if not self.planner.stance[leg]]
        return f"{self.walking.gait_name}, swing {','.join(swing) or 'none'}"

    def _velocity_target(self, now: float) -> np.ndarray:
        """The base velocity commanded now: the mission's, or the operator's until it expires."""
        if self.mode == "autonomous" and self.mission is not None:
            return np.asarray(self.mission.velocity, dtype=float)
        return self._vel if now <= self._vel_until else np.zeros(3)

    def _support(self) -> list[str]:
        """The contact points the robot stands (or lies) on now: the fall check's ground."""
        if self.prone.active:
            return list(self.prone.mode.contacts)
        if self.teleop.active:
            return list(self.teleop.mode.feet_down())
        down = [leg for leg in self.body.legs if self.planner.stance[leg]]
        return down or self.body.legs

    # ---------------------------------------------------------------- missions and actions
    def load_mission(self, text: str) -> None:
        """Load a mission from its YAML text (MissionError when it is not valid)."""
        self.mission = MissionExecutor(load_mission(text))
        if self.mode != "autonomous":
            self.mission.pause(f"mode {self.mode}")

    def start_mission(self, name: str) -> None:
        """Load a mission: a name shipped in ``pronghorn/missions`` or a YAML file on the robot."""
        self.load_mission(mission_text(name))

    def start_press(self, marker: str, depth: float = 0.04) -> Press:
        """Press the target at ``marker`` with the LF foot (ValueError when busy or unknown)."""
        if self.prone.active or self.teleop.active:
            raise ValueError("busy: prone or manipulating already")
        if marker not in self.markers():
            raise ValueError(
                f"unknown marker '{marker}' (in this world: {', '.join(self.markers()) or 'none'})"
            )
        self.press = Press(self.body, self.teleop.mode, self.perceive, marker, depth, why=self.perceive_why)
        return self.press

    def markers(self) -> list[str]:
        """The site's targets (its tag registry's)."""
        return list(self.vision.markers)

    def perceive(self, marker: str, need_axis: bool = True):
        """A marker's target point and axis in the estimated world frame (the robot's map), or None.

        Asks for the head camera's frames for the next second (at ``perception.rate_hz``).
        """
        self.vision.want("head", self.loop.frame.stamp, self.params["perception.rate_hz"])
        return self.vision.locate(marker, need_axis)

    def perceive_why(self, marker: str) -> str:
        """Why ``perceive`` gives nothing for the marker."""
        return self.vision.why(marker)

    def inspect(self) -> tuple[dict | None, str]:
        """The thermal hot spot (pixel, bearing, marker) from a frame at most 1 s old, or why not yet."""
        if self.params["perception.simulated"]:
            reading = self.thermal_reading()
            ok = np.isfinite(reading)
            return ({"thermal_max_c": reading} if ok else None), ("" if ok else "no thermal image")
        now = self.loop.frame.stamp
        self.vision.want("thermal", now, self.params["perception.rate_hz"])
        spot = self.vision.hot_spot
        if spot is not None and now - spot.stamp <= 1.0:
            self.thermal_max_c, self.thermal_stamp = spot.temperature_c, self.clock()
            return spot.report(), ""
        return None, self.vision.reasons.get("thermal", "")

    def thermal_reading(self) -> float:
        """The thermal image's maximum now [°C]: a camera feed's (≤ 1 s old), else the camera's."""
        if self.clock() - self.thermal_stamp <= 1.0:
            return self.thermal_max_c
        camera = self.perception.thermal
        reading = camera.max_temperature() if camera is not None else float("nan")
        if not np.isfinite(reading):
            self.warnings.append(f"thermal camera: {getattr(camera, 'error', '') or 'no image'}")
            return float("nan")
        self.thermal_max_c, self.thermal_stamp = reading, self.clock()
        return reading

    # the MissionRobot interface (``autonomy.mission``)
    def pose(self) -> np.ndarray:  # noqa: D102
        return self.loop.q

    def stop(self, category: int, now: float, reason: str) -> None:  # noqa: D102
        self.safety.trigger_estop(category, now, reason)

    def link_lost(self, now: float) -> None:  # noqa: D102
        self.safety.link_lost(now)

    def set_gait(self, name: str) -> None:  # noqa: D102
        self.walking.set_gait(name)

    def gait_settled(self, name: str) -> bool:  # noqa: D102
        return self.walking.gait_settled(name)

    def set_mu(self, mu: float, shift_omega: float | None = None) -> None:  # noqa: D102
        self.planner.set(mu=mu)
        if shift_omega is not None:
            self.planner.params.shift_omega = shift_omega

    def push(self, strokes: int) -> None:  # noqa: D102
        self.prone.request(strokes, stand_after=True)

    def push_state(self) -> tuple[bool, int, str]:  # noqa: D102
        return self.prone.idle, self.prone.strokes_done, self.prone.failed

    # ---------------------------------------------------------------- outputs
    def status(self) -> dict:
        """What ``status`` publishes: the estimate, never the simulator's truth."""
        q, v = self.loop.q, self.loop.v
        return dict(
            mode=self.mode,
            gait=self.walking.gait_name,
            walk_gait=self.walking.walk_gait,
            mu=float(self.ctrl.mu),
            mu_estimate=float(self.planner.grip.mu),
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
            max_torque=float(np.abs(self.tau).max()),
            deadline_misses=self.safety.deadline_misses,
            teleop=self.teleop.mode.state,
            foot_force=self.teleop.link.force,  # fed back: the observer's (zero while unavailable)
            thermal_max_c=self.thermal_max_c,
        )
