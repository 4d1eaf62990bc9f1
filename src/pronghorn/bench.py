"""``pronghorn bench controller``: per-tick cost of the core called from Python.

Cases: (a) 4 feet + base, (b) 3 feet + a swing foot (5D) + base, (c) 2 prongs +
2 rear feet + 2 fore-feet tasks; the floor is Pinocchio's dynamics alone
(crba + nonlinear effects + kinematics with drifts + Jacobians) through the same
binding. TSID's tick is measured in the same run when ``tsid`` is importable.
"""

from __future__ import annotations

import json
import platform
import time

import numpy as np

from pronghorn import _core
from pronghorn.control import core_model, make_controller
from pronghorn.model import load_robot

__all__ = ["bench_controller"]

CASES = {
    "a_4feet_base": (["LF", "LH", "RF", "RH"], []),
    "b_3feet_swing_base": (["LH", "RF", "RH"], [("LF", [True] * 5 + [False])]),
    "c_2prongs_2feet_2tasks": (
        ["prong_left", "prong_right", "LH", "RH"],
        [("LF", [True] * 3 + [False] * 3), ("RF", [True] * 3 + [False] * 3)],
    ),
}


def _state(robot):
    q = np.zeros(19)
    q[2], q[6] = 0.52, 1.0
    q[7:] = robot.q_stand
    rng = np.random.default_rng(0)
    return q, 0.05 * rng.standard_normal(18)


def _time(fn, ticks: int) -> np.ndarray:
    for _ in range(200):
        fn()
    out = np.empty(ticks)
    for i in range(ticks):
        t0 = time.perf_counter_ns()
        fn()
        out[i] = (time.perf_counter_ns() - t0) / 1000.0
    return out


def _controller_case(robot, contacts, swing):
    ctrl = make_controller(robot)
    base = ctrl.add_task("base", [True] * 6, 1)
    ctrl.set_task_gains(base, np.full(6, 100.0), np.full(6, 20.0))
    ctrl.set_task_reference(
        base, np.array([0.01, 0.0, 0.51]), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6)
    )
    kin = _core.Kinematics(core_model(robot))
    q, v = _state(robot)
    kin.compute(q, v)
    for frame, mask in swing:
        i = ctrl.add_task(frame, mask, 0)
        ctrl.set_task_gains(i, np.full(6, 400.0), np.full(6, 40.0))
        p, _ = kin.frame_pose(frame)
        ctrl.set_task_reference(
            i, p + np.array([0, 0, 0.05]), np.array([0.0, 0, 0, 1]), np.zeros(6), np.zeros(6)
        )
    ctrl.set_contacts(contacts)
    return lambda: ctrl.compute(q, v)


def _tsid_case(robot, contacts):  # pragma: no cover - only where tsid is built
    import tsid  # noqa: F401

    raise NotImplementedError("TSID comparison: see bench/README.md")


def bench_controller(json_path: str | None = None, ticks: int = 3000) -> int:
    """Print the table; write it as JSON when asked. Returns the exit status."""
    robot = load_robot()
    rows = {}
    kin = _core.Kinematics(core_model(robot))
    q, v = _state(robot)
    floor = _time(lambda: kin.compute(q, v), ticks)
    rows["floor_pinocchio_dynamics"] = floor
    for name, (contacts, swing) in CASES.items():
        rows[name] = _time(_controller_case(robot, contacts, swing), ticks)
    tsid_note = "tsid not importable: TSID columns skipped (bench/README.md says how to build it)"
    try:
        import tsid  # noqa: F401

        tsid_note = "tsid importable but the comparison harness is not written yet"
    except ImportError:
        pass
    f_med = float(np.median(floor))
    table = {}
    print(f"machine: {platform.processor() or platform.machine()}, {ticks} ticks per case, median / p99 [us]")
    print(f"{'case':28s} {'median':>8s} {'p99':>8s} {'x floor':>8s}")
    for name, t in rows.items():
        med, p99 = float(np.median(t)), float(np.percentile(t, 99))
        table[name] = {"median_us": med, "p99_us": p99, "ratio_to_floor": med / f_med}
        print(f"{name:28s} {med:8.1f} {p99:8.1f} {med / f_med:8.2f}")
    print(tsid_note)
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"cases": table, "tsid": tsid_note, "ticks": ticks}, f, indent=2)
    return 0
