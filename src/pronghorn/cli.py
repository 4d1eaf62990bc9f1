"""``pronghorn`` command line: run | plot | bench.

Exit status: 0 when a scenario met its targets, 1 when it ran but missed them,
2 on bad usage or bad input (one-line reason, no traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        print(f"pronghorn: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="pronghorn", description="Whole-body loco-manipulation control with variable autonomy.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scenario headless in MuJoCo")
    r.add_argument("scenario")
    r.add_argument("--robot", default="anymal_c")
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
    pl = sub.add_parser("plot", help="redraw the figures from a recording")
    pl.add_argument("file")
    pl.add_argument("--out", required=True)
    b = sub.add_parser("bench", help="benchmarks")
    b.add_argument("what", choices=["controller", "ekf"])
    b.add_argument("--json", metavar="FILE")
    b.add_argument("--ticks", type=int, default=3000)
    return p


def _cmd_run(args) -> int:
    from pronghorn.runner import RunConfig, run
    from pronghorn.scenarios.base import BadParameter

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


def _cmd_plot(args) -> int:
    from pronghorn.record.plots import plot_recording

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
    from pronghorn.bench import bench_controller, bench_ekf

    if args.what == "ekf":
        return bench_ekf(args.json, args.ticks)
    return bench_controller(args.json, args.ticks)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pronghorn`` command."""
    args = _parser().parse_args(argv)
    handlers = {"run": _cmd_run, "plot": _cmd_plot, "bench": _cmd_bench}
    return handlers[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
