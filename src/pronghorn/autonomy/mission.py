"""Missions: a YAML list of steps that the robot carries out in autonomous mode.

```yaml
name: square
on_failure: abort        # abort (stand and stop the mission) | skip (go on with the next step)
geofence: {x: [-1, 2], y: [-1, 2]}   # optional (world, m): leaving it aborts with a category 1 stop
steps:
  - gait: trot
  - walk: {distance: 1.0, speed: 0.3}     # forward, in the base's yaw frame [m, m/s]
  - turn: {deg: 90, rate: 0.4}            # in place [deg, rad/s]
  - mu: 0.2                               # the controller's friction coefficient
  - wait: 1.0                             # [s]
  - stand: {}
```

Each step has a success check computed from the estimated state (distance walked, yaw turned)
and a timeout (``timeout: s`` on the step, default twice its nominal time plus 5 s). A step
that times out fails and the mission's ``on_failure`` policy applies. The executor pauses when
an operator takes the lease or leaves autonomous mode (the robot stands, the step's progress is
kept) and resumes the same step when told to. Steps the node cannot do yet (prone push, press a
target, inspect) are refused when the mission is loaded, not half-way through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Mission", "MissionExecutor", "MissionError", "load_mission"]

STEP_KINDS = ("walk", "turn", "mu", "gait", "wait", "stand")


class MissionError(ValueError):
    """A mission file that cannot be run (the reason is the message)."""


@dataclass(frozen=True)
class Step:
    """One validated mission step."""

    kind: str
    args: dict
    timeout_s: float


@dataclass(frozen=True)
class Mission:
    """A validated mission: its steps and what a failed step does."""

    name: str
    steps: tuple[Step, ...]
    on_failure: str = "abort"
    geofence: tuple[float, float, float, float] | None = None  # x_min, x_max, y_min, y_max (world)


def _number(step: int, kind: str, args: dict, key: str, lo: float, hi: float, default=None) -> float:
    value = args.get(key, default)
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise MissionError(f"step {step} ({kind}): '{key}' must be a number") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise MissionError(f"step {step} ({kind}): '{key}' = {value} not in [{lo}, {hi}]")
    return value


def load_mission(text: str) -> Mission:
    """Parse and validate a mission (YAML text); ``MissionError`` with the first problem."""
    import yaml

    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise MissionError(f"not valid YAML: {str(err).splitlines()[0]}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("steps"), list) or not doc["steps"]:
        raise MissionError("a mission is a mapping with a non-empty 'steps' list")
    policy = doc.get("on_failure", "abort")
    if policy not in ("abort", "skip"):
        raise MissionError(f"on_failure must be abort or skip, got '{policy}'")
    fence = doc.get("geofence")
    if fence is not None:
        if not isinstance(fence, dict) or set(fence) != {"x", "y"}:
            raise MissionError("geofence needs x: [min, max] and y: [min, max] (world, m)")
        try:
            x0, x1 = (float(v) for v in fence["x"])
            y0, y1 = (float(v) for v in fence["y"])
        except (TypeError, ValueError):
            raise MissionError("geofence bounds must be two numbers each") from None
        if not (np.all(np.isfinite([x0, x1, y0, y1])) and x0 < x1 and y0 < y1):
            raise MissionError("geofence bounds must be finite and increasing")
        fence = (x0, x1, y0, y1)
    steps = []
    for i, raw in enumerate(doc["steps"], 1):
        if not isinstance(raw, dict) or len([k for k in raw if k != "timeout"]) != 1:
            raise MissionError(f"step {i}: one kind per step (e.g. '- walk: {{distance: 1}}')")
        kind = next(k for k in raw if k != "timeout")
        if kind not in STEP_KINDS:
            raise MissionError(f"step {i}: unknown step '{kind}' (valid: {', '.join(STEP_KINDS)})")
        value = raw[kind]
        args = value if isinstance(value, dict) else {"value": value}
        if kind == "walk":
            d = _number(i, kind, args, "distance", -20.0, 20.0)
            v = _number(i, kind, args, "speed", 0.05, 0.6, 0.15)
            nominal = abs(d) / v
            args = {"distance": d, "speed": v}
        elif kind == "turn":
            deg = _number(i, kind, args, "deg", -720.0, 720.0)
            rate = _number(i, kind, args, "rate", 0.1, 1.0, 0.3)
            nominal = math.radians(abs(deg)) / rate
            args = {"deg": deg, "rate": rate}
        elif kind == "mu":
            args = {"value": _number(i, kind, args, "value", 0.05, 2.0)}
            nominal = 0.0
        elif kind == "gait":
            name = args.get("value", args.get("name"))
            if name not in ("stand", "static_walk", "trot"):
                raise MissionError(f"step {i} (gait): unknown gait '{name}'")
            args, nominal = {"name": name}, 0.0
        elif kind == "wait":
            args = {"value": _number(i, kind, args, "value", 0.0, 600.0)}
            nominal = args["value"]
        else:
            args, nominal = {}, 1.0
        timeout = raw.get("timeout", 2.0 * nominal + 5.0)
        timeout = _number(i, kind, {"timeout": timeout}, "timeout", 0.1, 3600.0)
        steps.append(Step(kind, args, timeout))
    return Mission(str(doc.get("name", "mission")), tuple(steps), policy, fence)


@dataclass
class MissionExecutor:
    """Runs a ``Mission`` on a ``RobotNode`` (``step`` once per tick, in autonomous mode)."""

    mission: Mission
    index: int = 0
    state: str = "running"  # running | paused | done | aborted
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    log: list[str] = field(default_factory=list)
    _t_start: float | None = None
    _origin: np.ndarray | None = None
    _yaw0: float = 0.0
    _progress: float = 0.0
    _measured: float = 0.0
    _resuming: bool = False
    _started: bool = False

    @property
    def name(self) -> str:
        """The mission's name."""
        return self.mission.name

    @property
    def step_name(self) -> str:
        """The current step, e.g. ``3/10 turn (running)``."""
        if self.state in ("done", "aborted"):
            return self.state
        s = self.mission.steps[self.index]
        return f"{self.index + 1}/{len(self.mission.steps)} {s.kind} ({self.state})"

    def pause(self, why: str) -> None:
        """Stop at a safe state (the robot stands); the step keeps its progress."""
        if self.state == "running":
            self.state = "paused"
            self._started = self._t_start is not None
            self.velocity = np.zeros(3)
            self.log.append(f"paused: {why}")

    def resume(self, why: str) -> None:
        """Go on with the step that was paused."""
        if self.state == "paused":
            self.state = "running"
            # the step restarts its clock and measures from here, keeping what it had done
            self._t_start, self._progress, self._resuming = None, self._measured, self._started
            self.log.append(f"resumed: {why}")

    def step(self, node, now: float) -> None:
        """Advance the current step (called by the node each tick in autonomous mode)."""
        if self.state != "running":
            self.velocity = np.zeros(3)
            return
        s = self.mission.steps[self.index]
        q = node.estimated_q
        fence = self.mission.geofence
        if fence is not None and not (fence[0] <= q[0] <= fence[1] and fence[2] <= q[1] <= fence[3]):
            self.state, self.velocity = "aborted", np.zeros(3)
            self.log.append(f"left the geofence at ({q[0]:.2f}, {q[1]:.2f}) m: aborted, category 1 stop")
            node.safety.trigger_estop(1, now, f"mission '{self.name}' left its geofence")
            return
        yaw = _yaw(q)
        if self._t_start is None:
            self._t_start = now
            self._origin, self._yaw0 = q[0:2].copy(), yaw
            if not self._resuming:
                self._on_start(node, s)
            self._resuming = False
        elapsed = now - self._t_start
        done = False
        if s.kind == "walk":
            walked = self._measured = self._progress + float(np.linalg.norm(q[0:2] - self._origin))
            done = walked >= abs(s.args["distance"])
            self.velocity = np.array([math.copysign(s.args["speed"], s.args["distance"]), 0.0, 0.0])
        elif s.kind == "turn":
            turned = self._measured = self._progress + abs(_wrap(yaw - self._yaw0))
            done = turned >= math.radians(abs(s.args["deg"])) - 0.02
            self.velocity = np.array([0.0, 0.0, math.copysign(s.args["rate"], s.args["deg"])])
        elif s.kind == "wait":
            done = elapsed >= s.args["value"]
        else:
            done = True
        if done:
            self.log.append(f"step {self.index + 1} {s.kind}: done in {elapsed:.2f} s")
            self._next()
        elif elapsed > s.timeout_s:
            self.log.append(f"step {self.index + 1} {s.kind}: timed out after {s.timeout_s:.1f} s")
            if self.mission.on_failure == "abort":
                self.state, self.velocity = "aborted", np.zeros(3)
            else:
                self._next()

    def _on_start(self, node, s: Step) -> None:
        from pronghorn.robot.node import make_gait

        if s.kind == "mu":
            node.planner.set(mu=s.args["value"])
        elif s.kind == "gait":
            node.walk_gait = s.args["name"]
            if s.args["name"] == "stand":
                node.planner.request_gait(make_gait("stand"))
        elif s.kind == "stand":
            self.velocity = np.zeros(3)

    def _next(self) -> None:
        self.velocity = np.zeros(3)
        self.index += 1
        self._t_start, self._progress, self._measured = None, 0.0, 0.0
        if self.index >= len(self.mission.steps):
            self.state = "done"


def _yaw(q: np.ndarray) -> float:
    x, y, z, w = q[3:7]  # Pinocchio's order
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
