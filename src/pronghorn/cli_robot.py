"""``pronghorn robot`` and ``pronghorn plant``: the processes that talk Zenoh (see :mod:`pronghorn.cli`).

Kept apart from the command line's parser and its offline commands (run, plot, bench); the
heavy imports stay inside the functions, so that ``pronghorn --help`` stays fast and
``pronghorn robot --io`` never imports the simulator.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from typing import Any, NamedTuple

__all__ = ["cmd_plant", "cmd_robot"]


def _overrides(items: list[str]) -> list[tuple[str, str]] | None:
    out = []
    for item in items:
        if "=" not in item:
            print(f"pronghorn: error: --set expects KEY=VALUE, got '{item}'", file=sys.stderr)
            return None
        k, v = item.split("=", 1)
        out.append((k.strip(), v.strip()))
    return out


def _prefix(args) -> str:
    """The key prefix: ``--prefix``, else ``pronghorn/NAME`` (a robot file's own name)."""
    if args.prefix:
        return args.prefix
    name = args.robot
    if name.endswith((".yaml", ".yml")):
        from pronghorn.model.robot_file import robot_name

        name = robot_name(name)
    return f"pronghorn/{name}"


def _robot_node(args, cfg):
    """The robot program: on a plant process (``--io``), else on the simulated robot in process.

    Returns (node, plant or None, cameras or None).
    """
    if args.io:  # nothing of the simulator is imported in this process
        from pronghorn.model import load_robot
        from pronghorn.robot.node import RobotNode
        from pronghorn.robot.remote import connect_plant

        if args.world != "flat" or args.stages and args.mission == "orca":
            raise ValueError("with --io the world is the plant's (--world, --mission orca go to it)")
        n_joints = len(load_robot(cfg.robot).joint_names)
        prefix = _prefix(args)
        io, perception = connect_plant(args.io, prefix, n_joints, cfg.control_rate, not args.free_running)
        if args.free_running:
            args.realtime = 0.0  # the plant's frames pace the loop
        return RobotNode(cfg, io, perception, clock=time.time), None, None
    from pronghorn.scenarios.worlds import plant_of, simulated_node

    node = simulated_node(cfg, world=args.world, clock=time.time)
    plant = plant_of(node)
    # the frames keep the simulated time: the physics is paced to --realtime times the wall clock,
    # so the control time must be the simulation's (at 2x the gaits would run at half speed)
    cameras = None
    if not args.no_cameras:
        from pronghorn.sim.cameras import Cameras

        cameras = Cameras(plant.sim, plant.world.camera_params(plant.params), seed=cfg.seed)
    return node, plant, cameras


def _scene(plant) -> list[dict] | None:
    """The world's geometry for the console's 3D view (None: no simulated world in this process)."""
    if plant is None:
        return None
    from pronghorn.sim.world import scene_geometry

    return scene_geometry(plant.sim)


class _RobotProcess(NamedTuple):
    """What ``pronghorn robot`` runs, and what it has to close or report at exit."""

    node: Any
    plant: Any  # None with --io: the simulated robot is another process's
    tracker: Any  # the course's StageTracker (--stages), else None
    recorder: Any  # the NodeRecorder (--record), else None
    server: Any


def _start_robot(args, overrides: list[tuple[str, str]], prefix: str) -> _RobotProcess:
    """Build the node (with its mission, stage tracker and recorder) and its Zenoh server."""
    from pronghorn.comm.authority import GateParams
    from pronghorn.robot.node import NodeConfig
    from pronghorn.robot.server import RobotServer

    cfg = NodeConfig(
        robot=args.robot,
        seed=args.seed,
        overrides=overrides,
        gate=GateParams(tokens=tuple(args.token)),
        mode=args.mode,
        cmd_vel=args.cmd_vel,
        deadline_stop=True if args.deadline_stop else None,
    )
    node, plant, cameras = _robot_node(args, cfg)
    if args.mission == "orca" and args.world == "orca":
        from pronghorn.scenarios.course import course_mission

        node.load_mission(course_mission(plant.params))
    elif args.mission:
        node.start_mission(args.mission)
    tracker = None
    if args.stages and plant is not None:
        if args.world != "orca":
            raise ValueError("--stages needs --world orca")
        from pronghorn.scenarios.orca import StageTracker

        tracker = StageTracker(plant.sim, plant.params, node.robot)
        node.after_tick = lambda now: tracker.update(plant.sim.time)
    recorder = None
    if args.record:
        from pronghorn.robot.recording import NodeRecorder

        os.makedirs(os.path.dirname(args.record) or ".", exist_ok=True)
        recorder = NodeRecorder(args.record, node, truth=plant.io.truth if plant is not None else None)
    foxglove = None
    if args.foxglove is not None:
        from pronghorn.robot.foxglove_bridge import FoxgloveBridge

        on_cmd_vel = node.submit_cmd_vel if args.cmd_vel else None
        foxglove = FoxgloveBridge(node.robot, args.foxglove_host, args.foxglove, on_cmd_vel=on_cmd_vel)
    server = RobotServer(
        node,
        prefix,
        args.listen,
        args.connect,
        args.zenoh_config,
        args.realtime,
        recorder=recorder,
        cameras=cameras,
        scene=_scene(plant),
        truth=plant.io.truth if plant is not None else None,  # on truth/odom, beside the estimate
        foxglove=foxglove,
    )
    return _RobotProcess(node, plant, tracker, recorder, server)


def _stop_robot(args, proc: _RobotProcess) -> None:
    """Close the plant link and the recording, and write the stages and the round-trip times."""
    node, plant = proc.node, proc.plant
    if hasattr(node.loop.io, "close"):
        node.loop.io.close()
    if proc.recorder is not None:
        proc.recorder.close()
        print(f"pronghorn robot: recorded {args.record}", flush=True)
    if args.stages:
        _write_stages(args.stages, proc.tracker, node, plant.sim.time if plant is not None else None)
        print(f"pronghorn robot: stages in {args.stages}", flush=True)
    if getattr(node.loop.io, "latency_s", None):
        import numpy as np

        lat = np.array(node.loop.io.latency_s) * 1e6
        med, p99 = np.median(lat), np.percentile(lat, 99)
        print(f"pronghorn robot: plant round trip median {med:.0f} us, p99 {p99:.0f} us", flush=True)


def cmd_robot(args) -> int:
    """``pronghorn robot``: serve the robot node on Zenoh until ``--duration`` or Ctrl-C (2: bad input)."""
    if not args.no_cameras:  # offscreen rendering; read by MuJoCo when it is first imported
        os.environ.setdefault("MUJOCO_GL", "egl")

    from pronghorn.params import BadParameter
    from pronghorn.robot.server import serve_forever

    overrides = _overrides(args.set)
    if overrides is None:
        return 2
    # the control loop shares the interpreter with the Zenoh callbacks: at Python's default 5 ms
    # GIL switch interval a callback could hold the tick past its 2.5 ms deadline (measured: 1229
    # misses in a driven course run, and a deadline stop)
    sys.setswitchinterval(0.0005)
    try:
        prefix = _prefix(args)
        proc = _start_robot(args, overrides, prefix)
    except (BadParameter, ValueError, KeyError, OSError) as e:
        print(f"pronghorn: error: {e.args[0] if e.args else e}", file=sys.stderr)
        return 2
    where = args.listen or args.connect or [args.zenoh_config or "tcp/127.0.0.1:7447"]
    fox = proc.server.foxglove
    fox = f"; foxglove on ws://{args.foxglove_host}:{fox.port}" if fox is not None else ""
    print(f"pronghorn robot: {prefix} on {', '.join(where)}{fox} (Ctrl-C stops)", flush=True)
    try:
        serve_forever(proc.server, args.duration)
    finally:
        _stop_robot(args, proc)
    return 0


def _write_stages(path: str, tracker, node=None, sim_time=None) -> None:
    """The course's stages (the plant's truth) and the robot program's safety figures, as JSON."""
    doc = {}
    if tracker is not None:
        doc.update(
            stages=tracker.reached,
            stage_times_s=tracker.times,
            max_button_travel_m=tracker.button_max_m,
            box_xyz=[round(float(c), 3) for c in tracker.box_position()],
        )
    if sim_time is not None:
        doc["sim_time_s"] = sim_time
    if node is not None:
        doc.update(
            safety=node.safety.state,
            qp_failures=node.qp_failures,
            qp_failure_log=node.qp_failure_log,
            safety_events=[f"{e.time:.2f}: {e.what}" for e in node.safety.events],
            deadline_misses=node.safety.deadline_misses,
            stale_frames=node.safety.stale_frames,
        )
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)


def cmd_plant(args) -> int:
    """``pronghorn plant``: serve the simulated robot on Zenoh until ``--duration`` or a signal."""
    from pronghorn.params import BadParameter
    from pronghorn.scenarios.worlds import make_plant
    from pronghorn.sim.plant import PlantServer

    overrides = _overrides(args.set)
    if overrides is None:
        return 2
    try:
        plant = make_plant(args.world, args.robot, 400.0, overrides, args.seed)
        prefix = _prefix(args)
        server = PlantServer(
            plant.io, plant.perception, prefix, args.listen, None, not args.free_running, args.realtime
        )
        tracker = None
        if args.stages:
            if args.world != "orca":
                raise ValueError("--stages needs --world orca")
            from pronghorn.scenarios.orca import StageTracker

            tracker = StageTracker(plant.sim, plant.params, plant.io.robot)
            server.after_step = tracker.update
    except (BadParameter, ValueError, KeyError, OSError) as e:
        print(f"pronghorn: error: {e.args[0] if e.args else e}", file=sys.stderr)
        return 2
    mode = "free-running" if args.free_running else "lockstep"
    where = ", ".join(args.listen or ["default"])
    print(f"pronghorn plant: {prefix} ({args.world}, {mode}) on {where}", flush=True)
    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    signal.signal(signal.SIGINT, lambda *_: server.stop())
    try:
        server.run(args.duration)
    finally:
        server.close()
        if tracker is not None:
            _write_stages(args.stages, tracker, sim_time=plant.sim.time)
    return 0
