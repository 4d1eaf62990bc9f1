"""Missions: a YAML list of steps that the robot carries out in autonomous mode.

```yaml
name: square
on_failure: abort        # abort (stand and stop the mission) | skip (go on with the next step)
on_link_lost: stop       # stop (category 1) | continue (needs a geofence): a watching console went silent
geofence: {x: [-1, 2], y: [-1, 2]}   # optional (world, m): leaving it aborts with a category 1 stop
steps:
  - gait: trot
  - walk: {distance: 1.0, speed: 0.3}     # along the heading held at the step's start [m, m/s]
  - walk: {distance: 0.5, direction: -90} # ... or at an angle to it (-90: to the right) [deg]
  - turn: {deg: 90, rate: 0.4}            # in place [deg, rad/s]
  - mu: {value: 0.2, shift_omega: 4.0}    # the controller's friction coefficient (and base shift)
  - wait: 1.0                             # [s]
  - prone_push: {strokes: 1}              # lie on the prongs, push with both fore legs, stand up
  - inspect: {}                           # the thermal image's hot spot, into the report
  - approach: {marker: estop_button, standoff: 0.75, lateral: 0.25}   # a base pose seen from a marker
  - press: {marker: estop_button}         # on three legs, the left fore foot presses the marker's target
  - stand: {}
```

A key the loader does not know (at the top level, beside a step's kind, or among its arguments)
is refused, naming the key, the step and the valid keys: a misspelt key is never ignored.

Each step has a success check computed from the estimated state (distance walked, yaw turned,
the marker's pose as the cameras see it, the eq. 12 force of the press) and a timeout
(``timeout: s`` on the step, default twice its nominal time plus 5 s). A step that times out or
fails fails and the mission's ``on_failure`` policy applies. The executor pauses when an operator
takes the lease or leaves autonomous mode (the robot stands, the step's progress is kept) and
resumes the same step when told to. A console that handed the robot over keeps *watching*
(presence beats without the lease); when it goes silent for ``safety.link_timeout_s`` the
mission's ``on_link_lost`` policy applies: ``stop`` (the default) aborts with a category 1 stop,
``continue`` goes on, and is only accepted together with a geofence.

An ``approach`` steers by the marker's pose as the robot's map has it (detected in the camera's
frames, fused, carried by the estimator while out of view). While the marker's face direction is
not known yet it closes in along the line of sight; while the marker is not in the map at all it
searches, turning in place, and fails with the reason after a full turn. It never moves on a
guessed pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pronghorn.autonomy.approach import Approach, base_velocity, wrap, yaw_of

__all__ = ["Mission", "MissionExecutor", "MissionError", "MissionRobot", "load_mission", "mission_text"]


class MissionRobot(Protocol):
    """What a mission asks of the robot (``RobotNode`` implements it)."""

    def pose(self) -> np.ndarray:
        """The estimated configuration q (base position, quaternion x y z w, joints)."""

    def stop(self, category: int, now: float, reason: str) -> None:
        """A category 0 or 1 stop."""

    def link_lost(self, now: float) -> None:
        """The operator link is lost: a category 1 stop."""

    def set_gait(self, name: str) -> None:
        """The gait to walk with (now if walking, at its next all-feet-down instant)."""

    def gait_settled(self, name: str) -> bool:
        """No gait change pending, and the gait is ``name`` or the stand it waits in."""

    def set_mu(self, mu: float, shift_omega: float | None = None) -> None:
        """The controller's friction coefficient (and the base shift filter's bandwidth)."""

    def push(self, strokes: int) -> None:
        """Lie on the prongs, push ``strokes`` times with both fore legs, stand up."""

    def push_state(self) -> tuple[bool, int, str]:
        """(idle: standing with no push pending, strokes done so far, why the last push failed)."""

    def start_press(self, marker: str, depth: float):
        """Press the target at ``marker``; a handle with state, reason, pressed, peak_force_n."""

    def perceive(self, marker: str, need_axis: bool = True):
        """The marker's target point and axis in the estimated world frame, or None.

        With ``need_axis=False`` a target whose face's direction is not known yet (seen only from
        afar) is given with a NaN axis.
        """

    def perceive_why(self, marker: str) -> str:
        """Why ``perceive`` gives nothing for the marker now."""

    def inspect(self) -> tuple[dict | None, str]:
        """The thermal camera's hot spot (a report entry; None: not yet), or why there is none."""


STEP_KINDS = ("walk", "turn", "mu", "gait", "wait", "stand", "prone_push", "inspect", "approach", "press")
# the argument keys each step kind knows (a bare value, e.g. ``wait: 1.0``, is its 'value')
STEP_KEYS = {
    "walk": ("distance", "speed", "direction"),
    "turn": ("deg", "rate"),
    "mu": ("value", "shift_omega"),
    "gait": ("name", "value"),
    "wait": ("value",),
    "stand": (),
    "prone_push": ("strokes",),
    "inspect": (),
    "approach": ("marker", "standoff", "lateral", "speed"),
    "press": ("marker", "depth"),
}
MISSION_KEYS = ("name", "on_failure", "on_link_lost", "geofence", "steps")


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
    on_link_lost: str = "stop"


def _number(step: int, kind: str, args: dict, key: str, lo: float, hi: float, default=None) -> float:
    value = args.get(key, default)
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise MissionError(f"step {step} ({kind}): '{key}' must be a number") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise MissionError(f"step {step} ({kind}): '{key}' = {value} not in [{lo}, {hi}]")
    return value


def _args(step: int, kind: str, value) -> dict:
    """A step's arguments (a bare value is its 'value'); ``MissionError`` for a key it does not know."""
    known = STEP_KEYS[kind]
    if value is None:
        return {}
    if not isinstance(value, dict):
        if "value" in known:
            return {"value": value}
        if not known:
            raise MissionError(f"step {step} ({kind}): takes no arguments ('- {kind}: {{}}'), got '{value}'")
        raise MissionError(
            f"step {step} ({kind}): arguments are a mapping of {', '.join(known)}, got '{value}'"
        )
    for key in value:
        if key not in known:
            valid = ", ".join(known) or "none"
            hint = f"; 'timeout' goes beside '{kind}', not in it" if key == "timeout" else ""
            raise MissionError(f"step {step} ({kind}): unknown key '{key}' (valid: {valid}{hint})")
    return value


def mission_text(name: str) -> str:
    """A mission's YAML: a name shipped in ``pronghorn/missions``, else a file path (OSError if neither)."""
    from importlib.resources import files
    from pathlib import Path

    shipped = files("pronghorn").joinpath("missions", f"{name}.yaml")
    return shipped.read_text() if shipped.is_file() else Path(name).read_text()


def _document(text: str) -> dict:
    """The mission's YAML as a mapping with known top-level keys and a non-empty 'steps' list."""
    import yaml

    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise MissionError(f"not valid YAML: {str(err).splitlines()[0]}") from None
    if isinstance(doc, dict):
        for key in doc:
            if key not in MISSION_KEYS:
                raise MissionError(f"unknown top-level key '{key}' (valid: {', '.join(MISSION_KEYS)})")
    if not isinstance(doc, dict) or not isinstance(doc.get("steps"), list) or not doc["steps"]:
        raise MissionError("a mission is a mapping with a non-empty 'steps' list")
    return doc


def _geofence(fence) -> tuple[float, float, float, float] | None:
    """The 'geofence' entry as (x_min, x_max, y_min, y_max), None when there is none."""
    if fence is None:
        return None
    if not isinstance(fence, dict) or set(fence) != {"x", "y"}:
        raise MissionError("geofence needs x: [min, max] and y: [min, max] (world, m)")
    try:
        x0, x1 = (float(v) for v in fence["x"])
        y0, y1 = (float(v) for v in fence["y"])
    except (TypeError, ValueError):
        raise MissionError("geofence bounds must be two numbers each") from None
    if not (np.all(np.isfinite([x0, x1, y0, y1])) and x0 < x1 and y0 < y1):
        raise MissionError("geofence bounds must be finite and increasing")
    return (x0, x1, y0, y1)


def _step_kind(i: int, raw) -> str:
    """The kind of step ``i`` (its one key besides 'timeout'); ``MissionError`` if it has not one."""
    others = [k for k in raw if k != "timeout"] if isinstance(raw, dict) else []
    kinds = [k for k in others if k in STEP_KINDS]
    if len(kinds) == 1 and len(others) > 1:  # e.g. a misspelt 'timeout' beside the kind
        key = next(k for k in others if k not in STEP_KINDS)
        raise MissionError(f"step {i} ({kinds[0]}): unknown key '{key}' beside '{kinds[0]}' (valid: timeout)")
    if not isinstance(raw, dict) or len(others) != 1:
        raise MissionError(f"step {i}: one kind per step (e.g. '- walk: {{distance: 1}}')")
    kind = others[0]
    if kind not in STEP_KINDS:
        raise MissionError(f"step {i}: unknown step '{kind}' (valid: {', '.join(STEP_KINDS)})")
    return kind


def _step_args(i: int, kind: str, args: dict) -> tuple[dict, float]:
    """Step ``i``'s checked arguments, with defaults, and its nominal duration [s] (for the timeout)."""
    if kind == "walk":
        d = _number(i, kind, args, "distance", -20.0, 20.0)
        v = _number(i, kind, args, "speed", 0.05, 0.6, 0.15)
        direction = _number(i, kind, args, "direction", -180.0, 180.0, 0.0)
        return {"distance": d, "speed": v, "direction": direction}, abs(d) / v
    if kind == "turn":
        deg = _number(i, kind, args, "deg", -720.0, 720.0)
        rate = _number(i, kind, args, "rate", 0.1, 1.0, 0.3)
        return {"deg": deg, "rate": rate}, math.radians(abs(deg)) / rate
    if kind == "mu":
        mu = _number(i, kind, args, "value", 0.05, 2.0)
        omega = args.get("shift_omega")
        out = {"value": mu}
        if omega is not None:
            out["shift_omega"] = _number(i, kind, {"shift_omega": omega}, "shift_omega", 1.0, 20.0)
        return out, 0.0
    if kind == "prone_push":
        strokes = _number(i, kind, args, "strokes", 1, 5, 1)
        if strokes != int(strokes):
            raise MissionError(f"step {i} (prone_push): 'strokes' must be a whole number")
        return {"strokes": int(strokes)}, 30.0 + 14.0 * strokes
    if kind == "inspect":
        return {}, 1.0
    if kind in ("approach", "press"):
        marker = args.get("marker")
        if not isinstance(marker, str) or not marker:
            raise MissionError(f"step {i} ({kind}): 'marker' names the target (e.g. estop_button)")
        if kind == "approach":
            out = {
                "marker": marker,
                "standoff": _number(i, kind, args, "standoff", 0.3, 3.0),
                "lateral": _number(i, kind, args, "lateral", -1.0, 1.0, 0.0),
                "speed": _number(i, kind, args, "speed", 0.02, 0.3, 0.08),
            }
            return out, 60.0  # its distance is only known when the marker is seen: timeout 125 s
        return {"marker": marker, "depth": _number(i, kind, args, "depth", 0.0, 0.1, 0.04)}, 15.0
    if kind == "gait":
        name = args.get("value", args.get("name"))
        if name not in ("stand", "static_walk", "trot"):
            raise MissionError(f"step {i} (gait): unknown gait '{name}'")
        return {"name": name}, 0.0
    if kind == "wait":
        value = _number(i, kind, args, "value", 0.0, 600.0)
        return {"value": value}, value
    return {}, 1.0


def _step(i: int, raw) -> Step:
    """Step ``i`` (1-based) of the mission, validated, with its timeout."""
    kind = _step_kind(i, raw)
    args, nominal = _step_args(i, kind, _args(i, kind, raw[kind]))
    timeout = raw.get("timeout", 2.0 * nominal + 5.0)
    timeout = _number(i, kind, {"timeout": timeout}, "timeout", 0.1, 3600.0)
    return Step(kind, args, timeout)


def load_mission(text: str) -> Mission:
    """Parse and validate a mission (YAML text); ``MissionError`` with the first problem."""
    doc = _document(text)
    policy = doc.get("on_failure", "abort")
    if policy not in ("abort", "skip"):
        raise MissionError(f"on_failure must be abort or skip, got '{policy}'")
    link = doc.get("on_link_lost", "stop")
    if link not in ("stop", "continue"):
        raise MissionError(f"on_link_lost must be stop or continue, got '{link}'")
    if link == "continue" and doc.get("geofence") is None:
        raise MissionError("on_link_lost: continue needs a geofence")
    fence = _geofence(doc.get("geofence"))
    steps = tuple(_step(i, raw) for i, raw in enumerate(doc["steps"], 1))
    return Mission(str(doc.get("name", "mission")), steps, policy, fence, link)


@dataclass
class MissionExecutor:
    """Runs a ``Mission`` on a ``MissionRobot`` (``step`` once per tick, in autonomous mode)."""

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
    report: dict = field(default_factory=dict)  # what steps found (e.g. thermal_max_c), per step
    _link_noted: bool = False
    _press = None
    _strokes0: int = 0
    _approach: Approach = field(default_factory=Approach)
    _turned: float = 0.0  # this turn step's yaw so far, in its direction [rad]
    _yaw_last: float = 0.0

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

    def step(self, node: MissionRobot, now: float) -> None:
        """Advance the current step (called by the node each tick in autonomous mode)."""
        if self.state != "running":
            self.velocity = np.zeros(3)
            return
        s = self.mission.steps[self.index]
        q = node.pose()
        fence = self.mission.geofence
        if fence is not None and not (fence[0] <= q[0] <= fence[1] and fence[2] <= q[1] <= fence[3]):
            self.state, self.velocity = "aborted", np.zeros(3)
            self.log.append(f"left the geofence at ({q[0]:.2f}, {q[1]:.2f}) m: aborted, category 1 stop")
            node.stop(1, now, f"mission '{self.name}' left its geofence")
            return
        yaw = yaw_of(q)
        if self._t_start is None:
            self._t_start = now
            self._origin, self._yaw0 = q[0:2].copy(), yaw
            self._turned, self._yaw_last = 0.0, yaw
            if not self._resuming:
                self._on_start(node, s)
            self._resuming = False
        elapsed = now - self._t_start
        done, failed = False, ""
        if s.kind == "walk":
            heading = self._yaw0 + math.radians(s.args["direction"])
            line = np.array([math.cos(heading), math.sin(heading)])
            off = q[0:2] - self._origin
            walked = self._measured = self._progress + float(line @ off) * math.copysign(
                1.0, s.args["distance"]
            )
            done = walked >= abs(s.args["distance"])
            drift = float(line[0] * off[1] - line[1] * off[0])  # left of the line [m]
            v_W = math.copysign(s.args["speed"], s.args["distance"]) * line - np.clip(
                drift, -0.05, 0.05
            ) * np.array([-line[1], line[0]])
            self.velocity = base_velocity(v_W, yaw, self._yaw0)
        elif s.kind == "turn":
            # summed tick by tick: a turn past 180° is not the angle between its ends
            self._turned += math.copysign(1.0, s.args["deg"]) * wrap(yaw - self._yaw_last)
            self._yaw_last = yaw
            turned = self._measured = self._progress + self._turned
            done = turned >= math.radians(abs(s.args["deg"])) - 0.02
            self.velocity = np.array([0.0, 0.0, math.copysign(s.args["rate"], s.args["deg"])])
        elif s.kind == "wait":
            done = elapsed >= s.args["value"]
        elif s.kind == "gait":
            done = node.gait_settled(s.args["name"])
        elif s.kind == "prone_push":
            idle, strokes, why = node.push_state()
            done = idle and strokes >= self._strokes0 + s.args["strokes"]
            failed = f"prone push: {why}" if idle and not done and why else ""
        elif s.kind == "inspect":
            spot, failed = node.inspect()
            done = spot is not None
            if done:
                self.report[f"step {self.index + 1} inspect"] = spot
                self.report["thermal_max_c"] = spot["thermal_max_c"]
        elif s.kind == "approach":
            done, failed = self._approach.update(node, s.args, q, yaw, elapsed)
            self.velocity = self._approach.velocity
        elif s.kind == "press":
            press = self._press
            done = press.state == "done"
            failed = f"press: {press.reason}" if press.state == "failed" else ""
        else:
            done = True
        if done:
            self.log.append(f"step {self.index + 1} {s.kind}: done in {elapsed:.2f} s")
            self._report_press(s)
            self._next()
        elif failed or elapsed > s.timeout_s:
            why = failed or f"timed out after {s.timeout_s:.1f} s"
            self.log.append(f"step {self.index + 1} {s.kind}: {why}")
            self._report_press(s)
            if self.mission.on_failure == "abort":
                self.state, self.velocity = "aborted", np.zeros(3)
            else:
                self._next()

    def _report_press(self, s: Step) -> None:
        """A press step's outcome into the report, when the step ends."""
        if s.kind == "press":
            press = self._press
            self.report[f"step {self.index + 1} press"] = {
                "pressed": press.pressed,
                "peak_force_n": round(press.peak_force_n, 1),
            }

    def link_lost(self, node: MissionRobot, now: float) -> None:
        """The console that watched the mission went silent: the mission's ``on_link_lost`` policy."""
        if self.mission.on_link_lost == "continue":
            if not self._link_noted:
                self._link_noted = True
                self.log.append("console link lost: continuing inside the geofence (on_link_lost: continue)")
            return
        self.state, self.velocity = "aborted", np.zeros(3)
        self.log.append("console link lost: aborted, category 1 stop (on_link_lost: stop)")
        node.link_lost(now)

    def _on_start(self, node: MissionRobot, s: Step) -> None:
        if s.kind == "mu":
            node.set_mu(s.args["value"], s.args.get("shift_omega"))
        elif s.kind == "prone_push":
            self._strokes0 = node.push_state()[1]
            node.push(s.args["strokes"])
        elif s.kind == "press":
            self._press = node.start_press(s.args["marker"], s.args["depth"])
        elif s.kind == "gait":  # now if walking (at the next all-feet-down instant), else at the next walk
            node.set_gait(s.args["name"])
        elif s.kind == "stand":
            self.velocity = np.zeros(3)

    def _next(self) -> None:
        self.velocity = np.zeros(3)
        self.index += 1
        self._t_start, self._progress, self._measured = None, 0.0, 0.0
        self._approach = Approach()
        if self.index >= len(self.mission.steps):
            self.state = "done"
