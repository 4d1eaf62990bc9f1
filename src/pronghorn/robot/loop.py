"""``ControlLoop``: the robot program's one control loop.

Each tick: read (a ``SensorFrame`` through the ``RobotIO``) → sensor health (stale or missing
frames are safety faults) → estimate → arbitrate and plan (the ``Program``: the robot node's
modes and missions, or a scenario's references) → control (the whole-body controller) →
supervise (the program's checks on the result) → safety (guards and saturation) → write (a
``JointCommand``). ``pronghorn run``, ``pronghorn robot``, the course and the tests all run it;
there is no second loop.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pronghorn.robot_io import JointCommand, RobotIO, SensorFrame
from pronghorn.safety import SafetyLayer

__all__ = ["ControlLoop", "Program", "TickTimes"]

STAGES = ("read", "estimate", "plan", "control", "safety", "write")


class Program(Protocol):
    """What runs inside the loop: the robot node, or a scenario's references."""

    def estimator_contacts(self) -> list[bool]:
        """The feet the estimator may trust as stance now."""

    def plan(self, now: float, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """Arbitrate and set the controller's references; a joint torque of its own, or None."""

    def supervise(self, now: float, q: np.ndarray, v: np.ndarray, status, tau: np.ndarray) -> np.ndarray:
        """Checks after the controller (falls, solver failures); the torque to guard and send."""


@dataclass
class TickTimes:
    """Per-stage durations of the ticks run so far [s], one row per tick (``STAGES`` order)."""

    rows: np.ndarray
    n: int = 0

    def medians_us(self) -> dict[str, float]:
        """Median duration of each stage [µs]."""
        done = self.rows[: self.n]
        return {s: float(np.median(done[:, k]) * 1e6) if self.n else 0.0 for k, s in enumerate(STAGES)}


class ControlLoop:
    """read → estimate → plan → control → safety → write, once per ``tick()``.

    Args:
        io: The robot (``SimIO``, ``RemoteIO`` or a hardware driver).
        estimator: ``update(frame, contacts) -> (q, v)``.
        ctrl: The whole-body controller (``_core.WholeBodyController``).
        safety: The safety layer; it also judges the sensor frames' freshness.
        program: The ``Program`` run each tick.
        control_rate: [Hz].
        clock: The program's clock [s] (commands, leases); None: the frames' stamps. The control
            time is always the frames' stamps, and their age is judged on ``io.now()``.
        keep_times: Rows of per-stage timing to keep (0: none).
    """

    def __init__(
        self,
        io: RobotIO,
        estimator,
        ctrl,
        safety: SafetyLayer,
        program: Program,
        control_rate: float,
        clock=None,
        keep_times: int = 0,
    ) -> None:
        self.io, self.estimator, self.ctrl, self.safety, self.program = io, estimator, ctrl, safety, program
        self.period = 1.0 / control_rate
        self.clock = clock
        self.frame: SensorFrame | None = None  # the last frame received
        self.first_frame: SensorFrame | None = None  # read before the first tick (the start pose's)
        self.q: np.ndarray | None = None
        self.v: np.ndarray | None = None
        self.status = None
        self.tau = np.zeros(0)  # sent, after the safety layer
        self.tau_planned = np.zeros(0)  # the controller's (or the program's own), before it
        self.ticks = 0
        # ticks whose torque was clipped (by the controller's saturation or the safety layer's):
        # torques the controller's QP did not plan within the limits
        self.clipped_ticks = 0
        self.stage_s = (0.0,) * len(STAGES)  # the last tick's stage durations [s]
        self.last_tick_s = 0.0  # the control tick: estimate to safety (the I/O is the robot's)
        self.times = TickTimes(np.zeros((keep_times, len(STAGES))))

    def tick(self) -> None:
        """One control tick."""
        pc = time.perf_counter
        t0 = pc()
        frame, first = None, self.first_frame
        if first is not None and self.io.now() - first.stamp <= 2.0 * self.period:
            frame = first  # the start pose's frame, still fresh (lockstep): not read twice
        self.first_frame = None
        frame = frame or self.io.read()
        if frame is None and self.frame is None:
            raise RuntimeError("no sensor frame yet: the robot program cannot start")
        stamp = frame.stamp if frame is not None else self.frame.stamp
        now = self.clock() if self.clock is not None else stamp
        # the frame's age on the drivers' own clock (``RobotIO.now``): the control time is the
        # frames' stamps, the program's clock (commands, leases) may be another one
        self.safety.sensor_frame(None if frame is None else frame.stamp, self.io.now(), self.period, now)
        t1 = pc()
        if frame is not None:
            self.frame = frame
            self.q, self.v = self.estimator.update(frame, self.program.estimator_contacts())
        q, v = self.q, self.v
        t2 = pc()
        tau = self.program.plan(now, self.frame.stamp, q, v)
        t3 = pc()
        clipped = False
        if tau is None:
            self.status = self.ctrl.compute(q, v)
            tau = self.ctrl.tau
            clipped = self.ctrl.saturated
        t4 = pc()
        self.tau_planned = tau
        tau = self.program.supervise(now, q, v, self.status, tau)
        saturated = self.safety.saturated_ticks
        tau = self.safety.filter(tau, self.frame.q_j, self.frame.qd_j)
        self.clipped_ticks += clipped or self.safety.saturated_ticks != saturated
        self.tau = tau
        t5 = pc()
        self.last_tick_s = t5 - t1
        self.io.write(JointCommand(tau))
        t6 = pc()
        self.stage_s = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)  # ``STAGES`` order
        if self.ticks < len(self.times.rows):
            self.times.rows[self.ticks] = self.stage_s
            self.times.n = self.ticks + 1
        self.ticks += 1
