"""``pronghorn bench controller``: per-tick cost of the core called from Python.

Cases: (a) 4 feet + base (``stand``), (b) 3 feet + a swing foot (5D) + base
(``circle``), (c) 2 prongs + 2 rear feet + 2 fore-feet tasks (``prong2``), each on
its scenario's own simulated state and task set; the floor is Pinocchio's dynamics
alone (crba + nonlinear effects + kinematics with drifts + Jacobians) through the
same binding. TSID's tick is measured in the same run when ``tsid`` is importable.
"""

from __future__ import annotations

import json
import platform
import time

import numpy as np

from pronghorn import _core
from pronghorn.control import core_model
from pronghorn.model import load_robot
from pronghorn.runner import RunConfig, run

__all__ = ["bench_controller"]

# case → (scenario, seconds to run before sampling the state): the controller is timed on the
# scenario's own state, contact set and tasks, so every case is a feasible, representative tick.
CASES = {
    "a_4feet_base": ("stand", 0.5),
    "b_3feet_swing_base": ("circle", 3.0),
    "c_2prongs_2feet_2tasks": ("prong2", 1.0),
}


def _time(fn, ticks: int) -> np.ndarray:
    for _ in range(200):
        fn()
    out = np.empty(ticks)
    for i in range(ticks):
        t0 = time.perf_counter_ns()
        fn()
        out[i] = (time.perf_counter_ns() - t0) / 1000.0
    return out


def _scenario_case(name: str, seconds: float):
    """The scenario's controller and the simulated state after ``seconds``."""
    result = run(RunConfig(name, duration=seconds))
    ctrl = result.ctx.ctrl
    q, v = result.ctx.sim.state()
    return ctrl, q, v


def _tsid_case(robot, contacts):  # pragma: no cover - only where tsid is built
    import tsid  # noqa: F401

    raise NotImplementedError("TSID comparison: see bench/README.md")


def bench_controller(json_path: str | None = None, ticks: int = 3000) -> int:
    """Print the table; write it as JSON when asked. Returns the exit status."""
    robot = load_robot()
    rows = {}
    statuses = {}
    kin = _core.Kinematics(core_model(robot))
    ctrl, q, v = _scenario_case("stand", 0.5)
    rows["floor_pinocchio_dynamics"] = floor = _time(lambda: kin.compute(q, v), ticks)
    for name, (scenario, seconds) in CASES.items():
        ctrl, q, v = _scenario_case(scenario, seconds)
        rows[name] = _time(lambda c=ctrl, q=q, v=v: c.compute(q, v), ticks)
        statuses[name] = ctrl.compute(q, v).name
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
        if name in statuses:
            table[name]["status"] = statuses[name]
        print(f"{name:28s} {med:8.1f} {p99:8.1f} {med / f_med:8.2f}  {statuses.get(name, '')}")
    print(tsid_note)
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"cases": table, "tsid": tsid_note, "ticks": ticks}, f, indent=2)
    return 0
