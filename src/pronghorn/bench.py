"""``pronghorn bench controller | ekf | loop | sweep``: per-tick cost of the core and of the control loop.

``loop``: the robot program's ``ControlLoop`` on the ``walk`` and ``trot`` scenarios and on the robot
node running the ORCA course's mission (its first 40 s: the walk to the box and the prone push),
each tick split into the plant (MuJoCo's steps and the simulated sensors), the C++ core calls
(the controller, the EKF, the locomotion core, the kinematics) and the rest (Python).

Cases: (a) 4 feet + base (``stand``), (b) 3 feet + a swing foot (5D) + base
(``circle``), (c) 2 prongs + 2 rear feet + 2 fore-feet tasks (``prong2``), each on
its scenario's own simulated state and task set; the floor is Pinocchio's dynamics
alone (crba + nonlinear effects + kinematics with drifts + Jacobians) through the
same binding. TSID's tick is measured in the same run when ``tsid`` is importable.

``ekf``: one ``LeggedEkf.step`` (C++ core through the Python wrapper) per stance set, on
the readings of a standing robot, against the NumPy ``ReferenceEkf`` of the same maths.

``sweep``: a 20-run ``stand`` sweep on 1 and on 2 local Ray workers: the speedup, and Ray's
overhead per run.
"""

from __future__ import annotations

import json
import platform
import time

import numpy as np

from pronghorn import _core
from pronghorn.control import core_model
from pronghorn.model import DEFAULT_ROBOT, load_robot
from pronghorn.runner import RunConfig, run

__all__ = ["bench_controller", "bench_ekf", "bench_loop"]

# case → (scenario, seconds to run before sampling the state): the controller is timed on the
# scenario's own state, contact set and tasks, so every case is a feasible, representative tick.
CASES = {
    "a_4feet_base": ("stand", 0.5, []),
    # the circle's own task set: 5D foot > base position > base orientation. A single 6D
    # base task (controller.base_split=false, TSID's twin) measured slower, 15.0 vs 14.1 us:
    # its Λ_b|s is rank-deficient (4 of 6) and takes the eigen-decomposition branch
    "b_3feet_swing_base": ("circle", 3.0, []),
    "c_2prongs_2feet_2tasks": ("prong2", 1.0, []),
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


def _scenario_case(name: str, seconds: float, overrides=(), robot: str = DEFAULT_ROBOT):
    """The scenario's controller and the simulated state after ``seconds``."""
    result = run(RunConfig(name, robot=robot, duration=seconds, overrides=list(overrides)))
    ctrl = result.ctx.ctrl
    q, v = result.ctx.sim.state()
    return ctrl, q, v


def _tsid_cases(robot) -> dict[str, tuple[list[str], list]]:
    """TSID twins of cases (a) and (b): same robot, state, contact set and task set.

    Case → (contact feet, [(swing frame, task mask)]).
    """
    lifted = robot.manipulator  # the circle scenario's 5D foot
    return {
        "a_4feet_base": (list(robot.foot_names), []),  # the stand scenario's set
        "b_3feet_swing_base": (
            [f for f in robot.foot_names if f != lifted],
            [(robot.contact(lifted).parent_frame, [1, 1, 1, 1, 1, 0])],
        ),
    }


def _tsid_case(robot, contacts: list[str], swing: list, q: np.ndarray, v: np.ndarray):
    """TSID's tick (computeProblemData + solve + getActuatorForces) on the same problem.

    Contacts are TSID ContactPoints on the feet (μ 0.6, normal +z); the base is a TaskSE3Equality
    (6D) and each swing foot a masked TaskSE3Equality at a higher weight, as in TSID's examples.
    All TSID objects stay referenced from the returned closure (TSID aborts otherwise).
    """
    import pinocchio as pin
    import tsid

    wrapper = tsid.RobotWrapper(robot.urdf_path, [], pin.JointModelFreeFlyer(), False)
    form = tsid.InverseDynamicsFormulationAccForce("tsid", wrapper, False)
    form.computeProblemData(0.0, q, v)
    data = form.data()
    keep = [wrapper, form]
    for name in contacts:
        frame = robot.contact(name).parent_frame  # the foot's URDF frame
        c = tsid.ContactPoint(f"contact_{name}", wrapper, frame, np.array([0, 0, 1.0]), 0.6, 0.0, 1e3)
        c.setKp(100.0 * np.ones(3))
        c.setKd(20.0 * np.ones(3))
        c.useLocalFrame(False)
        c.setReference(wrapper.framePosition(data, wrapper.model().getFrameId(frame)))
        form.addRigidContact(c, 1e-5)
        keep.append(c)
    tasks = [("base", [1] * 6, 1.0, 100.0, 20.0)] + [(f, m, 10.0, 400.0, 40.0) for f, m in swing]
    for frame, mask, weight, kp, kd in tasks:
        task = tsid.TaskSE3Equality(f"task_{frame}", wrapper, frame)
        task.setKp(kp * np.ones(6))
        task.setKd(kd * np.ones(6))
        task.setMask(np.array(mask, dtype=float))
        form.addMotionTask(task, weight, 1, 0.0)
        pose = wrapper.framePosition(data, wrapper.model().getFrameId(frame))
        traj = tsid.TrajectorySE3Constant(f"traj_{frame}", pose)
        task.setReference(traj.computeNext())
        keep += [task, traj]
    solver = tsid.SolverHQuadProgFast("qp")
    solver.resize(form.nVar, form.nEq, form.nIn)
    keep.append(solver)

    def tick():
        problem = form.computeProblemData(0.0, q, v)
        sol = solver.solve(problem)
        return form.getActuatorForces(sol), keep

    return tick


def bench_controller(json_path: str | None = None, ticks: int = 3000, robot_name: str = DEFAULT_ROBOT) -> int:
    """Print the table; write it as JSON when asked. Returns the exit status.

    ``robot_name``: a shipped robot or a robot file; the prone case runs on robots with prongs.
    """
    robot = load_robot(robot_name)
    rows = {}
    statuses = {}
    kin = _core.Kinematics(core_model(robot))
    ctrl, q, v = _scenario_case("stand", 0.5, robot=robot_name)
    rows["floor_pinocchio_dynamics"] = floor = _time(lambda: kin.compute(q, v), ticks)
    cases = {k: c for k, c in CASES.items() if robot.prongs or not c[0].startswith("prong")}
    for name, (scenario, seconds, overrides) in cases.items():
        ctrl, q, v = _scenario_case(scenario, seconds, overrides, robot_name)
        rows[name] = _time(lambda c=ctrl, q=q, v=v: c.compute(q, v), ticks)
        statuses[name] = ctrl.compute(q, v).name
    tsid_note = "tsid not importable: TSID columns skipped (bench/README.md says how to build it)"
    tsid_rows = {}
    try:
        import importlib.metadata

        import tsid  # noqa: F401

        tsid_note = f"TSID {importlib.metadata.version('tsid')} measured in the same run"
    except ImportError:
        tsid = None
    if tsid is not None:
        for name, (contacts, swing) in _tsid_cases(robot).items():
            scenario, seconds, overrides = CASES[name]
            _, q, v = _scenario_case(scenario, seconds, overrides, robot_name)
            tsid_rows[name] = _time(_tsid_case(robot, contacts, swing, q, v), ticks)
    f_med = float(np.median(floor))
    table = {}
    print(
        f"robot: {robot.name}; machine: {platform.processor() or platform.machine()}, {ticks} ticks per case"
    )
    print("median / p99 [us]")
    print(f"{'case':28s} {'median':>8s} {'p99':>8s} {'x floor':>8s}")
    for name, t in rows.items():
        med, p99 = float(np.median(t)), float(np.percentile(t, 99))
        table[name] = {"median_us": med, "p99_us": p99, "ratio_to_floor": med / f_med}
        if name in statuses:
            table[name]["status"] = statuses[name]
        print(f"{name:28s} {med:8.1f} {p99:8.1f} {med / f_med:8.2f}  {statuses.get(name, '')}")
    for name, t in tsid_rows.items():
        med, p99 = float(np.median(t)), float(np.percentile(t, 99))
        ratio = med / table[name]["median_us"]
        table[name].update({"tsid_median_us": med, "tsid_p99_us": p99, "speedup_vs_tsid": ratio})
        print(
            f"{'tsid ' + name:28s} {med:8.1f} {p99:8.1f} {med / f_med:8.2f}  pronghorn is {ratio:.1f}x faster"
        )
    print(tsid_note)
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"robot": robot.name, "cases": table, "tsid": tsid_note, "ticks": ticks}, f, indent=2)
    return 0


# stance set → flags in the feet's role order (left fore, left hind, right fore, right hind)
EKF_CASES = {
    "4_stance": [True, True, True, True],
    "3_stance_1_swing": [False, True, True, True],
    "2_stance_trot": [True, False, False, True],
    "0_stance_flight": [False, False, False, False],
}


def bench_ekf(json_path: str | None = None, ticks: int = 3000, robot_name: str = DEFAULT_ROBOT) -> int:
    """Print the EKF step table (C++ wrapper vs NumPy reference); JSON when asked."""
    from pronghorn.estimation import LeggedEkf
    from pronghorn.estimation.ekf_reference import ReferenceEkf
    from pronghorn.sim.sensors import SensorReading

    robot = load_robot(robot_name)
    n = len(robot.joint_names)
    q = np.zeros(robot.nq)
    q[2] = 0.55
    q[6] = 1.0
    q[7:] = robot.q_stand
    v = np.zeros(robot.nq - 1)
    reading = SensorReading(
        t=0.0,
        acc=np.array([0.0, 0.0, 9.81]),
        gyro=np.zeros(3),
        q_j=np.array(robot.q_stand, dtype=float),
        qd_j=np.zeros(n),
        tau_j=np.zeros(n),
    )
    dt = 0.0025
    table = {}
    print(f"machine: {platform.processor() or platform.machine()}, EKF step, median / p99 [us]")
    print(f"{'case':20s} {'core':>8s} {'p99':>8s} {'numpy':>8s} {'speedup':>8s}")
    for name, contacts in EKF_CASES.items():
        core, ref = LeggedEkf(robot), ReferenceEkf(robot)
        core.reset(q, v)
        ref.reset(q, v)
        t_core = _time(lambda e=core, c=contacts: e.step(reading, c, dt), ticks)
        t_ref = _time(lambda e=ref, c=contacts: e.step(reading, c, dt), max(100, ticks // 10))
        med, p99, ref_med = (
            float(np.median(t_core)),
            float(np.percentile(t_core, 99)),
            float(np.median(t_ref)),
        )
        table[name] = {"median_us": med, "p99_us": p99, "numpy_median_us": ref_med, "speedup": ref_med / med}
        print(f"{name:20s} {med:8.1f} {p99:8.1f} {ref_med:8.1f} {ref_med / med:7.1f}x")
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"ekf": table, "ticks": ticks}, f, indent=2)
    return 0


# ---------------------------------------------------------------- the control loop


class _Timed:
    """A C++ object whose method calls add their duration to ``spent[0]`` and count in ``spent[1]``.

    Attributes pass through. The proxy's own cost per call (``_proxy_overhead_s``) is taken out
    of the Python share, where it would otherwise land.
    """

    def __init__(self, obj, spent: list) -> None:
        object.__setattr__(self, "_obj", obj)
        object.__setattr__(self, "_spent", spent)

    def __getattr__(self, name: str):
        attr = getattr(self._obj, name)
        if not callable(attr):
            return attr
        spent = self._spent

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return attr(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - t0
                spent[1] += 1

        return timed

    def __setattr__(self, name: str, value) -> None:
        setattr(self._obj, name, value)


def _proxy_overhead_s(repeat: int = 20000) -> float:
    """The median extra cost of one call through ``_Timed`` over the direct call [s]."""
    z = np.zeros(1)
    guard = _core.TorqueGuard(np.ones(1), -z - 1.0, z + 1.0, np.ones(1), 1.0)
    proxy = _Timed(guard, [0.0, 0])
    direct = _time(lambda: guard.apply(z, z, z, False, False), repeat)
    timed = _time(lambda: proxy.apply(z, z, z, False, False), repeat)
    return max(float(np.median(timed) - np.median(direct)), 0.0) * 1e-6


def _time_core(loop, planner, holders, spent: list) -> None:
    """Route every C++ call of the robot program (but the loop's own ``compute``) through ``_Timed``.

    Each attribute holding a ``_core`` object, on the program's objects reachable from the
    loop (its estimator and program, their modes, planners and filters, the ``holders``), is
    replaced by a timing proxy. The loop's ``ctrl.compute`` is the control stage, timed there.
    """
    core_types = tuple(t for t in vars(_core).values() if isinstance(t, type))
    proxies: dict[int, _Timed] = {}
    seen: set[int] = set()

    def visit(obj, depth: int) -> None:
        if depth > 6 or id(obj) in seen or not type(obj).__module__.startswith("pronghorn."):
            return
        seen.add(id(obj))
        for name, value in list(getattr(obj, "__dict__", {}).items()):
            if isinstance(value, core_types):
                proxy = proxies.setdefault(id(value), _Timed(value, spent))
                object.__setattr__(obj, name, proxy)
            elif callable(value) and getattr(value, "__self__", None) is not None:
                owner = value.__self__
                if isinstance(owner, core_types):  # a bound C++ method kept for speed
                    timed = proxies.setdefault(id(owner), _Timed(owner, spent))
                    object.__setattr__(obj, name, timed.__getattr__(value.__name__))
            elif isinstance(value, (list, tuple)):
                for item in value:
                    visit(item, depth + 1)
            elif isinstance(value, dict):
                for item in value.values():
                    visit(item, depth + 1)
            else:
                visit(value, depth + 1)

    seen.add(id(loop))  # the loop's ctrl stays untimed: its compute is the control stage
    for root in (loop.estimator, loop.program, loop.safety, planner, *holders):
        visit(root, 0)


def _loop_case(name: str):
    """(loop, planner, objects holding the kinematics) of a case, set up at its start."""
    if name == "node_orca":
        from pronghorn.robot.node import NodeConfig
        from pronghorn.scenarios.course import course_mission
        from pronghorn.scenarios.worlds import plant_of, simulated_node

        node = simulated_node(NodeConfig(mode="autonomous"), world="orca")
        node.load_mission(course_mission(plant_of(node).params))
        return node, node.loop, node.planner, [node.body, node.planner], node.tick
    from pronghorn.robot.loop import ControlLoop
    from pronghorn.runner import _ScenarioProgram, build, build_params, make_safety
    from pronghorn.scenarios import get_scenario

    scenario = get_scenario(name)
    np.random.seed(0)
    ctx = build(scenario, build_params(scenario, []), DEFAULT_ROBOT, 400.0)
    loop = ControlLoop(
        ctx.io, ctx.estimator, ctx.ctrl, make_safety(ctx.robot), _ScenarioProgram(scenario, ctx), 400.0
    )
    planner = scenario.planner
    return None, loop, planner, [ctx, planner], loop.tick


LOOP_CASES = {"walk": 20.0, "trot": 10.0, "node_orca": 40.0}


def bench_loop(json_path: str | None = None, cases=None, seconds: float | None = None) -> int:
    """The control loop's cost per tick: the plant, the C++ core calls, and the rest (Python).

    Each case runs twice from its start: plain, for the tick (estimate to safety) and the
    real-time factor; then with its C++ calls timed, for the split (medians per tick; the
    timing proxies' own cost is taken out of the Python share). ``cases``: names from
    ``LOOP_CASES`` (default all); ``seconds``: simulated time per case (default the case's own).
    """
    table = {}
    overhead = _proxy_overhead_s()
    print(f"machine: {platform.processor() or platform.machine()}, 400 Hz, median per tick [us]")
    columns = ("plant", "physics", "sensors", "core", "python", "tick")
    print(
        f"{'case':10s} {'ticks':>6s} "
        + " ".join(f"{c:>8s}" for c in columns)
        + "  x real time  p99 max >2.5ms"
    )
    for name in cases or LOOP_CASES:
        n = int((seconds or LOOP_CASES[name]) * 400)
        _, loop, planner, holders, tick = _loop_case(name)
        ticks = np.zeros(n)
        wall0 = time.perf_counter()
        for i in range(n):
            tick()
            ticks[i] = sum(loop.stage_s[1:5])
        wall = time.perf_counter() - wall0
        _, loop, planner, holders, tick = _loop_case(name)
        spent = [0.0, 0]
        _time_core(loop, planner, holders, spent)
        rows = np.zeros((n, 4))  # sensors (read), physics (write), core, program (estimate..safety)
        for i in range(n):
            spent[0], spent[1] = 0.0, 0
            t0 = time.perf_counter()
            tick()
            total = time.perf_counter() - t0
            r, _, _, c, _, w = loop.stage_s
            rows[i] = r, w, spent[0] + c, total - r - w - spent[0] - c - spent[1] * overhead
        med = {
            k: float(np.median(rows[:, j]) * 1e6)
            for j, k in enumerate(("sensors", "physics", "core", "python"))
        }
        med["plant"] = med["sensors"] + med["physics"]
        med["tick"] = float(np.median(ticks) * 1e6)
        med["tick_p99"] = float(np.percentile(ticks, 99) * 1e6)
        med["tick_max"] = float(ticks.max() * 1e6)
        med["over_period"] = int((ticks > 1.0 / 400.0).sum())  # the deadline monitor's misses
        med["real_time_factor"] = n / 400.0 / wall
        table[name] = med
        cells = " ".join(f"{med[c]:8.1f}" for c in columns)
        tail = f"{med['tick_p99']:6.0f} {med['tick_max']:6.0f} {med['over_period']:5d}"
        print(f"{name:10s} {n:6d} {cells}  {med['real_time_factor']:11.2f}  {tail}")
    print("plant: the simulated robot (MuJoCo steps and the simulated sensors); core: the C++ calls")
    print("(controller, EKF, locomotion core, kinematics); python: the rest of the robot program's tick;")
    print(f"tick: estimate to safety, uninstrumented (proxy cost {overhead * 1e6:.2f} us/call removed);")
    print("p99, max: of that tick [us]; >2.5ms: ticks over the 400 Hz period (the deadline monitor's misses)")
    if json_path:
        with open(json_path, "w") as f:
            json.dump({"cases": table, "proxy_overhead_us": overhead * 1e6}, f, indent=2)
    return 0


def bench_sweep(json_path: str | None = None, runs: int = 20, scenario: str = "stand") -> int:
    """The same ``runs``-run sweep (seeds 0..runs-1) on 1 then on 2 local Ray workers.

    Reports each sweep's wall time (Ray's start and stop included) and its runs' span (the first
    submission to the last row), the speedups, and Ray's overhead per run (a task's submission to
    its result, less the run's own time): over all runs, and over the runs after each worker's first
    (whose own time includes the worker's imports and model load).
    """
    import tempfile

    from pronghorn.sweep.engine import execute
    from pronghorn.sweep.plan import SweepPlan

    plan = SweepPlan(scenario=scenario, robot=DEFAULT_ROBOT, seeds=list(range(runs)))
    plan.validate()
    out: dict = {"machine": platform.processor() or platform.machine(), "scenario": scenario, "runs": runs}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            o = execute(plan.runs(), tmp, workers=workers)
        over = np.array(o.overhead_s)
        out[f"{workers}_workers"] = {
            **{k: getattr(o, k) for k in ("wall_s", "span_s", "ray_start_s", "ray_stop_s")},
            "succeeded": sum(1 for r in o.rows if r.get("success")),
            "overhead_mean_s": float(over.mean()),
            "overhead_max_s": float(over.max()),
            "overhead_after_first_mean_s": float(over[workers:].mean())
            if len(over) > workers
            else float("nan"),
        }
    one, two = out["1_workers"], out["2_workers"]
    out["speedup_wall"] = one["wall_s"] / two["wall_s"]
    out["speedup_span"] = one["span_s"] / two["span_s"]
    for w in ("1", "2"):
        r = out[f"{w}_workers"]
        print(
            f"{w} worker(s): {r['wall_s']:.1f} s in all (Ray's start {r['ray_start_s']:.1f} s, "
            f"stop {r['ray_stop_s']:.1f} s), runs' span {r['span_s']:.1f} s, "
            f"{r['succeeded']}/{runs} succeeded; Ray's overhead per run mean {r['overhead_mean_s']:.3f} s "
            f"(max {r['overhead_max_s']:.3f} s), after each worker's first run "
            f"{r['overhead_after_first_mean_s']:.3f} s"
        )
    print(
        f"speedup 2 vs 1 worker: {out['speedup_wall']:.2f}x in all, {out['speedup_span']:.2f}x over the runs"
    )
    if json_path:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=2)
    return 0


def bench_record(json_path: str | None = None, ticks: int = 12000) -> int:
    """``NodeRecorder.write_node``'s cost a tick (state ticks apart) standing, and the file's size."""
    import os
    import tempfile

    from pronghorn.robot.recording import NodeRecorder
    from pronghorn.scenarios.worlds import simulated_node

    node = simulated_node()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.mcap")
        rec = NodeRecorder(path, node, rate_hz=100.0)
        spent, states = [], []
        for _ in range(ticks):
            node.tick()
            before = rec._next_state
            t0 = time.perf_counter()
            rec.write_node(node)
            spent.append(time.perf_counter() - t0)
            states.append(rec._next_state != before)
        rec.close()
        size = os.path.getsize(path)
    us, states = np.array(spent) * 1e6, np.array(states)
    minutes = ticks / node.cfg.control_rate / 60.0
    out = {
        "machine": platform.processor() or platform.machine(),
        "ticks": ticks,
        "mean_us": float(us.mean()),
        "state_tick_median_us": float(np.median(us[states])),
        "state_tick_p99_us": float(np.percentile(us[states], 99)),
        "other_tick_median_us": float(np.median(us[~states])),
        "max_us": float(us.max()),
        "mb_per_minute": size / 1e6 / minutes,
    }
    print(", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in out.items()))
    if json_path:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=2)
    return 0
