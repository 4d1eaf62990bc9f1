"""The safety layer: the last stage before the actuators, under every operation mode.

Promises (``docs/RELIABILITY.md``), each tested by injecting the fault
(``tests/safety``):

- **Limits**: every output torque is saturated at the URDF effort limit; a joint past its
  velocity limit, or past a position limit and moving further out, gets damping instead of the
  controller's torque on that joint.
- **E-stop**, latched: category 0 puts out zero torque from the tick it is triggered; category 1
  is a controlled stop (zero velocity, stand), a sit (the base lowered to ``sit_height_m``), then
  zero torque once ``sit_s`` has passed. ``reset`` needs an explicit request while the operator's
  heartbeats are fresh, and never happens on its own.
- **Lost link**: the node calls ``link_lost`` when the lease holder's heartbeats stop; that is a
  category 1 stop (not latched as an E-stop: it ends when a new lease is acquired and reset).
- **Falls**: roll or pitch above ``fall_tilt_rad`` or the base below ``fall_height_m``: joints
  damped (no torque spikes), latched until acknowledged with ``reset``. A reset from any stop
  goes through ``rising`` (``rise_s``: the node raises the base back to its standing height).
- **Deadlines**: a control tick longer than ``deadline_s`` is counted; ``max_misses`` in a row
  trigger a category 1 stop.
- **Stale sensors**: every tick's ``SensorFrame`` is judged by its stamp: older than
  ``frame_max_periods`` control periods, or missing (none arrived, or the last one again), is
  counted; ``stale_frames_cat1`` in a row trigger a category 1 stop, and ``no_frame_cat0_s`` with
  no fresh frame at all a category 0 stop (torque off), latched like an E-stop.

A software stop is not a safety-rated stop: a real robot also needs its hard-wired E-stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pronghorn import _core

__all__ = ["SafetyLayer", "SafetyParams", "SafetyEvent"]


@dataclass
class SafetyParams:
    """Timeouts, stop sequence and thresholds of the safety layer."""

    command_expiry_s: float = 0.5  # default expiry of velocity commands
    link_timeout_s: float = 2.0  # operator heartbeats older than this: lost link
    stop_s: float = 1.0  # category 1: time to come to a stand
    sit_s: float = 2.0  # ... then to lower the base
    sit_height_m: float = 0.27  # the prongs are 0.26 m below the base origin
    rise_s: float = 3.0  # after a reset from a stop: back up to the standing height
    fall_tilt_rad: float = 0.8
    fall_height_m: float = 0.18
    damping_nms: float = 2.0  # joint damping when falling or guarding a limit [N m s/rad]
    deadline_s: float = 0.0025  # a tick longer than this is a miss (the node: its control period)
    max_misses: int = 8  # this many misses in a row (20 ms at 400 Hz): category 1 stop
    # damp a joint past its velocity or position limit (False: count such ticks only, as the
    # controller experiments of ``pronghorn run`` do)
    guard_joints: bool = True
    frame_max_periods: float = 2.0  # a sensor frame older than this many control periods is stale
    stale_frames_cat1: int = 3  # stale or missing frames in a row: category 1 stop
    no_frame_cat0_s: float = 0.025  # no fresh frame for this long: category 0 stop

    def validate(self) -> None:
        """Raise ValueError on an out-of-range setting."""
        for name in ("command_expiry_s", "link_timeout_s", "stop_s", "sit_s", "deadline_s", "damping_nms"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"safety.{name} must be > 0")
        if not 0.2 <= self.sit_height_m <= 0.6:
            raise ValueError("safety.sit_height_m must be in [0.2, 0.6] m")
        if self.max_misses < 1 or self.stale_frames_cat1 < 1:
            raise ValueError("safety.max_misses and safety.stale_frames_cat1 must be >= 1")
        if not (self.frame_max_periods >= 1.0 and self.no_frame_cat0_s > 0.0):
            raise ValueError("safety.frame_max_periods must be >= 1 and safety.no_frame_cat0_s > 0")


@dataclass(frozen=True)
class SafetyEvent:
    """A logged safety transition."""

    time: float
    what: str


@dataclass
class SafetyLayer:
    """Stop state machine and output guards.

    Args:
        effort_limit, position_limit (lo, hi), velocity_limit: The URDF limits (12 each).
    """

    effort_limit: np.ndarray
    position_limit: tuple[np.ndarray, np.ndarray]
    velocity_limit: np.ndarray
    params: SafetyParams = field(default_factory=SafetyParams)
    estop: str = "none"  # none | cat0 | cat1
    state: str = "ok"  # ok | stopping | sitting | torque_off | fallen | rising
    events: list[SafetyEvent] = field(default_factory=list)
    deadline_misses: int = 0
    saturated_ticks: int = 0
    guarded_ticks: int = 0
    _t_stop: float = 0.0
    stale_frames: int = 0
    _misses_in_row: int = 0
    _link_lost: bool = False
    _stale_in_row: int = 0
    _last_stamp: float = -np.inf
    _last_fresh: float | None = None

    def __post_init__(self) -> None:
        self.params.validate()
        self.effort_limit = np.asarray(self.effort_limit, dtype=float)
        self.velocity_limit = np.asarray(self.velocity_limit, dtype=float)
        lo, hi = self.position_limit
        self.position_limit = (np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
        self._guard = None  # the C++ TorqueGuard, built on the first tick (params may change before)
        self._guard_damping = None

    # ---------------------------------------------------------------- requests
    def trigger_estop(self, category: int, now: float, reason: str = "operator") -> None:
        """Latch an E-stop (0: torque off now; 1: stop, sit, torque off)."""
        if category not in (0, 1):
            raise ValueError(f"E-stop category {category} (valid: 0, 1)")
        if category == 0:
            self.estop, self.state = "cat0", "torque_off"
        elif self.estop != "cat0":
            self.estop = "cat1"
            self._begin_stop(now)
        self.events.append(SafetyEvent(now, f"E-stop category {category} ({reason})"))

    def link_lost(self, now: float) -> None:
        """The operator's heartbeats stopped: a category 1 stop."""
        if not self._link_lost:
            self._link_lost = True
            self.events.append(SafetyEvent(now, "operator link lost"))
            if self.state == "ok":
                self._begin_stop(now)

    def reset(self, now: float, link_fresh: bool) -> tuple[bool, str]:
        """Clear a latched stop; refused unless the operator's heartbeats are fresh."""
        if not link_fresh:
            return False, "reset refused: no fresh operator heartbeat"
        if self.state == "ok" and self.estop == "none":
            return True, ""
        self.events.append(SafetyEvent(now, f"reset from {self.state}, E-stop {self.estop}"))
        was = self.state
        self.estop, self._link_lost = "none", False
        self.state = "rising" if was != "ok" else "ok"
        self._t_stop = now
        return True, ""

    # ---------------------------------------------------------------- tick
    @property
    def stopped(self) -> bool:
        """Motion commands are overridden (a stop in progress or done, or rising from one)."""
        return self.state != "ok"

    def phase(self, now: float) -> str:
        """Advance the category 1 sequence; the node follows it (stand, then lower the base)."""
        if self.state == "stopping" and now - self._t_stop >= self.params.stop_s:
            self.state = "sitting"
        if self.state == "rising" and now - self._t_stop >= self.params.rise_s:
            self.state = "ok"
            self.events.append(SafetyEvent(now, "standing again"))
        if self.state == "sitting" and now - self._t_stop >= self.params.stop_s + self.params.sit_s:
            self.state = "torque_off"
            self.events.append(SafetyEvent(now, "sat down: torque off"))
        return self.state

    def check_fall(self, now: float, R_WB: np.ndarray, base_height: float) -> bool:
        """Latch ``fallen`` on a large tilt or a low base (not while sitting or torque-off)."""
        if self.state in ("fallen", "torque_off", "sitting"):
            return self.state == "fallen"
        tilt = math.acos(min(max(float(R_WB[2, 2]), -1.0), 1.0))
        low = base_height < self.params.fall_height_m and self.state != "rising"
        if tilt > self.params.fall_tilt_rad or low:
            self.state = "fallen"
            what = f"fall detected (tilt {tilt:.2f} rad, height {base_height:.2f} m)"
            self.events.append(SafetyEvent(now, what))
            return True
        return False

    def deadline(self, tick_s: float, now: float, stop: bool = True) -> None:
        """Count a tick that took ``tick_s``; repeated misses stop the robot (when ``stop``)."""
        if tick_s > self.params.deadline_s:
            self.deadline_misses += 1
            self._misses_in_row += 1
            if stop and self._misses_in_row == self.params.max_misses and self.state == "ok":
                self.events.append(SafetyEvent(now, f"{self._misses_in_row} deadline misses in a row"))
                self._begin_stop(now)
        else:
            self._misses_in_row = 0

    def sensor_frame(
        self, stamp: float | None, clock: float, period: float, now: float | None = None
    ) -> bool:
        """Judge this tick's sensor frame (``stamp`` None: none arrived); True when it is fresh.

        Stale: older than ``frame_max_periods`` periods on the drivers' ``clock``, or not newer than
        the last one. ``stale_frames_cat1`` in a row: category 1 stop; no fresh frame for
        ``no_frame_cat0_s`` of ``clock``: category 0. The stops are logged at the robot's ``now``
        (default: ``clock``).
        """
        p = self.params
        now = clock if now is None else now
        fresh = (
            stamp is not None and stamp > self._last_stamp and clock - stamp <= p.frame_max_periods * period
        )
        if stamp is not None:
            self._last_stamp = max(self._last_stamp, stamp)
        if fresh:
            self._stale_in_row, self._last_fresh = 0, clock
            return True
        self.stale_frames += 1
        self._stale_in_row += 1
        if self._last_fresh is None:
            self._last_fresh = clock
        if self._stale_in_row == p.stale_frames_cat1 and self.estop == "none":
            self.trigger_estop(1, now, f"{self._stale_in_row} stale sensor frames in a row")
        if clock - self._last_fresh >= p.no_frame_cat0_s - 1e-9 and self.estop != "cat0":
            ms = 1e3 * (clock - self._last_fresh)
            self.trigger_estop(0, now, f"no fresh sensor frame for {ms:.0f} ms")
        return False

    def filter(self, tau: np.ndarray, q_joints: np.ndarray, v_joints: np.ndarray) -> np.ndarray:
        """The torque to apply: zero, damping or the controller's, guarded and saturated.

        The arithmetic is the C++ ``TorqueGuard`` (one call on the tick: the NumPy form took
        ~19 µs in ~15 operations on 12-vectors, measured on this machine).
        """
        tau = np.asarray(tau, dtype=float)
        if self.state == "torque_off":
            return np.zeros_like(tau)
        p = self.params
        if self._guard is None or self._guard_damping != p.damping_nms:
            lo, hi = self.position_limit
            self._guard = _core.TorqueGuard(self.effort_limit, lo, hi, self.velocity_limit, p.damping_nms)
            self._guard_damping = p.damping_nms
        out, guarded, saturated = self._guard.apply(
            tau,
            np.asarray(q_joints, dtype=float),
            np.asarray(v_joints, dtype=float),
            self.state == "fallen",
            p.guard_joints,
        )
        self.guarded_ticks += guarded
        self.saturated_ticks += saturated
        return out

    def _begin_stop(self, now: float) -> None:
        self.state, self._t_stop = "stopping", now
