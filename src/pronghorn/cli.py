"""``pronghorn`` command line: run | sweep | robot | plant | console | plot | bench.

``robot`` and ``plant`` (the processes on Zenoh) are in :mod:`pronghorn.cli_robot`.

Exit status: 0 when a scenario met its targets, 1 when it ran but missed them,
2 on bad usage or bad input (one-line reason, no traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from pronghorn.cli_robot import cmd_plant, cmd_robot
from pronghorn.model.description import DEFAULT_ROBOT

__all__ = ["main"]


_ROBOT_HELP = f"a shipped robot (pronghorn robots; default {DEFAULT_ROBOT}) or a robot file PATH.yaml"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        print(f"pronghorn: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="pronghorn", description="Whole-body loco-manipulation control with variable autonomy.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scenario headless in MuJoCo")
    r.add_argument("scenario")
    r.add_argument("--robot", default=DEFAULT_ROBOT, help=_ROBOT_HELP)
    r.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    r.add_argument("--control-rate", type=float, default=400.0, help="controller rate [Hz] (default 400)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter")
    r.add_argument("--metrics", metavar="FILE.json")
    r.add_argument("--record", metavar="FILE.mcap")
    r.add_argument("--plots", metavar="DIR")
    r.add_argument(
        "--viewer", action="store_true", help="replay the run in the MuJoCo viewer (needs a display)"
    )
    r.add_argument("--seed", type=int, default=0)
    from pronghorn.sweep.command import add_arguments as sweep_arguments

    sweep_arguments(sub.add_parser("sweep", help="a scenario over seeds and parameters, as Ray tasks"))
    _add_robot(sub)
    _add_plant(sub)
    co = sub.add_parser("console", help="the operator console (--headless: commands from stdin)")
    co.add_argument("--headless", action="store_true")
    co.add_argument("--name", default="console")
    co.add_argument("--prefix", default=f"pronghorn/{DEFAULT_ROBOT}")
    co.add_argument("--connect", action="append", default=None, metavar="ENDPOINT")
    co.add_argument("--zenoh-config", default=None, metavar="FILE")
    co.add_argument("--token", default="", help="robot lease token; and the web page's (default: random)")
    co.add_argument("--host", default="127.0.0.1", help="web console address")
    co.add_argument("--port", type=int, default=8080, help="web console port")
    _add_tools(sub)
    return p


def _add_robot(sub) -> None:
    """``pronghorn robot``'s arguments."""
    rb = sub.add_parser("robot", help="the robot program on Zenoh (on a simulated robot, or --io a plant)")
    rb.add_argument(
        "--robot", default=DEFAULT_ROBOT, help="a shipped robot (pronghorn robots) or a PATH.yaml"
    )
    rb.add_argument("--prefix", default=None, help="key prefix (default pronghorn/<robot>)")
    rb.add_argument("--listen", action="append", default=None, metavar="ENDPOINT")
    rb.add_argument("--connect", action="append", default=None, metavar="ENDPOINT", help="e.g. a router")
    rb.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh config (TLS, user/password)")
    rb.add_argument("--realtime", type=float, default=1.0, help="pace factor (0: as fast as possible)")
    rb.add_argument("--duration", type=float, default=None, help="stop after this much robot time [s]")
    rb.add_argument("--token", action="append", default=[], help="access token(s) for the lease")
    rb.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    rb.add_argument("--seed", type=int, default=0)
    rb.add_argument("--no-cameras", action="store_true", help="do not render the RGB and thermal feeds")
    rb.add_argument(
        "--world", choices=["flat", "orca"], default="flat", help="flat ground or the ORCA course"
    )
    rb.add_argument("--mode", choices=["semi", "autonomous", "teleop"], default="semi", help="starting mode")
    rb.add_argument(
        "--stages",
        metavar="FILE.json",
        help="with --world orca: write the course's stages (from the simulation) at exit",
    )
    rb.add_argument(
        "--mission",
        default=None,
        help="load a mission: a shipped name, a YAML file, or 'orca' (the course's)",
    )
    rb.add_argument(
        "--record", metavar="FILE.mcap", help="record joint states, odometry and status (valid after a crash)"
    )
    rb.add_argument(
        "--io",
        metavar="ENDPOINT",
        default=None,
        help="run against a `pronghorn plant` listening here (no simulator in this process)",
    )
    rb.add_argument("--free-running", action="store_true", help="with --io: the plant runs on wall time")
    fox_help = "serve the robot to Foxglove (WebSocket, ws://HOST:PORT; 0: a free port)"
    rb.add_argument("--foxglove", type=int, default=None, metavar="PORT", help=fox_help)
    rb.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST", help="its address")
    cmd_vel_help = "accept geometry_msgs/Twist on <prefix>/cmd_vel (and Foxglove's /cmd_vel), under the lease"
    rb.add_argument("--cmd-vel", action="store_true", help=cmd_vel_help)
    rb.add_argument(
        "--deadline-stop", action="store_true", help="stop on 8 missed deadlines on a lockstep plant too"
    )


def _add_plant(sub) -> None:
    """``pronghorn plant``: the simulated robot behind the seam."""
    pt = sub.add_parser("plant", help="the simulated robot as its own process (the hardware seam on Zenoh)")
    pt.add_argument("--world", choices=["flat", "orca"], default="flat")
    pt.add_argument(
        "--robot", default=DEFAULT_ROBOT, help="a shipped robot (pronghorn robots) or a PATH.yaml"
    )
    pt.add_argument("--prefix", default=None, help="key prefix (default pronghorn/<robot>)")
    pt.add_argument("--listen", action="append", default=None, metavar="ENDPOINT")
    pt.add_argument("--free-running", action="store_true", help="step on wall time (default: lockstep)")
    pt.add_argument("--realtime", type=float, default=1.0, help="free-running pace factor")
    pt.add_argument("--duration", type=float, default=None, help="stop after this much simulated time [s]")
    pt.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="sim.* and world keys")
    pt.add_argument("--seed", type=int, default=0)
    pt.add_argument("--stages", metavar="FILE.json", help="with --world orca: the course's stages at exit")


def _add_tools(sub) -> None:
    """The commands around the robot: plot, robots, bench."""
    pl = sub.add_parser("plot", help="redraw the figures from a recording")
    pl.add_argument("file")
    pl.add_argument("--out", required=True)
    sub.add_parser("robots", help="the shipped robot descriptions (--robot NAME, or a .yaml path)")
    b = sub.add_parser("bench", help="benchmarks")
    b.add_argument("what", choices=["controller", "ekf", "loop", "sweep", "record"])
    b.add_argument("--json", metavar="FILE")
    b.add_argument("--ticks", type=int, default=3000)
    b.add_argument("--robot", default=DEFAULT_ROBOT, help=_ROBOT_HELP + " (controller and ekf)")


def _cmd_run(args) -> int:
    if not args.viewer:  # offscreen rendering (the orca mission's thermal inspection), read at import
        os.environ.setdefault("MUJOCO_GL", "egl")
    from pronghorn.params import BadParameter
    from pronghorn.runner import RunConfig, run

    overrides = []
    for item in args.set:
        if "=" not in item:
            print(f"pronghorn: error: --set expects KEY=VALUE, got '{item}'", file=sys.stderr)
            return 2
        k, v = item.split("=", 1)
        overrides.append((k.strip(), v.strip()))
    if args.viewer and not os.environ.get("DISPLAY"):
        print("pronghorn: error: --viewer needs a display (DISPLAY is not set)", file=sys.stderr)
        return 2
    for path in (args.metrics, args.record):
        if path:
            os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    cfg = RunConfig(
        scenario=args.scenario,
        robot=args.robot,
        duration=args.duration,
        control_rate=args.control_rate,
        overrides=overrides,
        seed=args.seed,
        record=args.record,
        progress=sys.stderr.isatty(),
        keep_trajectory=args.viewer,
    )
    try:
        result = run(cfg)
    except (BadParameter, ValueError, KeyError) as e:
        msg = e.args[0] if e.args else str(e)
        print(f"pronghorn: error: {msg}", file=sys.stderr)
        return 2
    doc = result.document
    _print_summary(doc)
    if args.metrics:
        with open(args.metrics, "w") as f:
            json.dump(doc, f, indent=2)
    if args.plots:
        paths = result.scenario.plots(result.ctx, args.plots)
        for path in paths:
            print(f"  plot: {path}")
    if args.viewer:
        _replay(result)
    return 0 if doc["success"] else 1


def _print_summary(doc) -> None:
    print(
        f"{doc['scenario']} ({doc['robot']}): {'SUCCESS' if doc['success'] else 'FAILED'}"
        f"{'  (fell)' if doc['fell'] else ''}"
    )
    tm = doc["timing"]
    print(
        f"  sim {doc['sim_time_s']:.2f} s at {doc['control_rate_hz']:.0f} Hz; "
        f"tick median {tm['tick_us_median']:.0f} us, p99 {tm['tick_us_p99']:.0f} us; "
        f"{tm['real_time_factor']:.1f}x real time"
    )
    for k, v in doc["metrics"].items():
        if isinstance(v, dict):
            v = ", ".join(f"{a}={b:.4g}" if isinstance(b, float) else f"{a}={b}" for a, b in v.items())
        elif isinstance(v, float):
            v = f"{v:.4g}"
        print(f"  {k}: {v}")


def _replay(result) -> None:
    """Replay the recorded run in MuJoCo's viewer at real time (closes when the window does)."""
    import time

    import mujoco
    import mujoco.viewer

    sim = result.ctx.sim
    frames = result.ctx.series("qpos")
    period = 1.0 / result.document["control_rate_hz"]
    with mujoco.viewer.launch_passive(sim.model, sim.data) as viewer:
        for qpos in frames:
            if not viewer.is_running():
                return
            sim.data.qpos[:] = qpos
            mujoco.mj_forward(sim.model, sim.data)
            viewer.sync()
            time.sleep(period)


CONSOLE_HELP = """commands, one per line:
  acquire | takeover | release         the lease
  velocity VX VY WZ [SECONDS]          repeated at 20 Hz for SECONDS (default: once)
  mode autonomous|semi|teleop
  gait stand|static_walk|trot   mu VALUE   base_height VALUE
  estop 0|1 | reset
  status | wait SECONDS | quit"""


def _cmd_console(args) -> int:
    import time

    from pronghorn.console import ConsoleClient, LeaseRefused

    try:
        c = ConsoleClient(args.name, args.prefix, args.connect, None, args.zenoh_config, args.token)
    except ValueError as e:
        print(f"pronghorn: error: {e}", file=sys.stderr)
        return 2
    if not args.headless:
        return _serve_web(c, args)
    print(CONSOLE_HELP, flush=True)
    code = 0
    try:
        for line in sys.stdin:
            words = line.split()
            if not words:
                continue
            cmd, rest = words[0], words[1:]
            try:
                if cmd == "quit":
                    break
                elif cmd in ("acquire", "takeover"):
                    print(f"lease {c.acquire(takeover=cmd == 'takeover')}", flush=True)
                elif cmd == "release":
                    c.release()
                elif cmd == "velocity":
                    v = [float(x) for x in rest[:3]]
                    seconds = float(rest[3]) if len(rest) > 3 else 0.0
                    t0 = time.time()
                    while True:
                        c.velocity(*v)
                        if time.time() - t0 >= seconds:
                            break
                        time.sleep(0.05)
                elif cmd == "mode":
                    c.mode(rest[0])
                elif cmd == "gait":
                    c.action("gait", argument=rest[0])
                elif cmd in ("mu", "base_height"):
                    c.action(cmd, value=float(rest[0]))
                elif cmd == "estop":
                    c.estop(int(rest[0]))
                elif cmd == "reset":
                    c.reset()
                elif cmd == "status":
                    s = c.status()
                    keys = ("mode", "gait", "mu", "lease_holder", "estop", "safety", "accepted", "rejected")
                    fields = " ".join(f"{k}={s[k]}" for k in keys)
                    pos = " ".join(f"{x:.3f}" for x in s["base_position"])
                    print(f"status {fields} base=[{pos}] warnings={s['warnings'][-1:]}", flush=True)
                elif cmd == "wait":
                    time.sleep(float(rest[0]))
                else:
                    print(f"error: unknown command '{cmd}'", flush=True)
            except (IndexError, ValueError, LeaseRefused, TimeoutError) as e:
                print(f"error: {e}", flush=True)
                code = 1
    finally:
        c.close()
    return code


def _serve_web(client, args) -> int:
    import secrets
    import signal
    import threading

    from pronghorn.console.web import WebConsole

    token = args.token or secrets.token_urlsafe(12)
    try:
        web = WebConsole(client, token, args.host, args.port)
    except (OSError, ValueError) as e:
        print(f"pronghorn: error: web console on {args.host}:{args.port}: {e}", file=sys.stderr)
        client.close()
        return 2
    done = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: done.set())
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    web.start()
    print(f"pronghorn console: open {web.url}", flush=True)
    done.wait()
    web.stop()
    client.close()
    return 0


def _cmd_plot(args) -> int:
    from pronghorn.scenarios.replot import plot_recording

    if not os.path.exists(args.file):
        print(f"pronghorn: error: no such file: {args.file}", file=sys.stderr)
        return 2
    try:
        paths = plot_recording(args.file, args.out)
    except ValueError as e:
        print(f"pronghorn: error: {e}", file=sys.stderr)
        return 2
    for p in paths:
        print(f"  plot: {p}")
    return 0


def _cmd_bench(args) -> int:
    from pronghorn.bench import bench_controller, bench_ekf, bench_loop, bench_record, bench_sweep

    if args.what == "record":
        return bench_record(args.json)
    if args.what == "sweep":
        return bench_sweep(args.json)
    if args.what == "loop":
        return bench_loop(args.json)
    if args.what == "ekf":
        return bench_ekf(args.json, args.ticks, args.robot)
    return bench_controller(args.json, args.ticks, args.robot)


def _cmd_sweep(args) -> int:
    from pronghorn.sweep.command import cmd_sweep

    return cmd_sweep(args)


def _cmd_robots(args) -> int:
    """One line per shipped description: its name, size, joints, feet, prongs, cameras and file."""
    from pronghorn.model.description import from_file
    from pronghorn.model.robot_file import RobotFileError, shipped_robots
    from pronghorn.model.scaling import Similarity

    for name, path in sorted(shipped_robots().items()):
        try:
            d = from_file(path)
        except (RobotFileError, FileNotFoundError) as err:
            print(f"{name}: cannot be loaded: {err}")
            continue
        feet = ", ".join(c.name for c in d.feet)
        prongs = ", ".join(c.name for c in d.prongs) or "none"
        cameras = ", ".join(c.name for c in d.cameras) or "none"
        s = Similarity.of(d)
        print(
            f"{name}: {d.mass:.1f} kg, legs {d.leg_length:.3f} m (scale {s.size:g}), stands at "
            f"{d.standing_height:.2f} m; {len(d.joint_names)} joints; feet {feet}; prongs {prongs}; "
            f"cameras {cameras}  ({path})"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pronghorn`` command."""
    args = _parser().parse_args(argv)
    handlers = {
        "run": _cmd_run,
        "sweep": _cmd_sweep,
        "robot": cmd_robot,
        "plant": cmd_plant,
        "console": _cmd_console,
        "plot": _cmd_plot,
        "bench": _cmd_bench,
        "robots": _cmd_robots,
    }
    return handlers[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
