"""``pronghorn sweep``: the arguments into a ``SweepPlan``, checked, run on Ray, reported.

Exit status: 0 when every run of the sweep is in the table (whatever the runs' outcomes: the
table and ``summary.md`` say those), 2 on bad arguments (one line, before anything starts), 130
on Ctrl-C (the table then holds the runs finished so far; rerun the same command to finish it).
"""

from __future__ import annotations

import json
import os
import shlex
import sys
from pathlib import Path

from pronghorn.sweep.plan import SweepError, SweepPlan, parse_grid, parse_random, parse_seeds

__all__ = ["add_arguments", "cmd_sweep", "plan_of"]


def add_arguments(p) -> None:
    """The ``sweep`` subcommand's arguments on parser ``p``."""
    p.add_argument("scenario")
    from pronghorn.model.description import DEFAULT_ROBOT

    p.add_argument(
        "--robot", default=DEFAULT_ROBOT, help=f"a shipped robot or a PATH.yaml (default {DEFAULT_ROBOT})"
    )
    p.add_argument("--seeds", default="0", help="seeds: 0-99, 0,3,7 or a mix (default 0)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=v1,v2,...", help="a swept parameter")
    p.add_argument(
        "--random",
        action="append",
        default=[],
        metavar="KEY=DIST",
        help="a parameter drawn per run: uniform(a,b), randint(a,b) or choice(v1,...)",
    )
    p.add_argument(
        "--samples", type=int, default=1, help="draws of the --random parameters per grid point and seed"
    )
    p.add_argument("--sample-seed", type=int, default=0, help="the random draws' seed (default 0)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a fixed override")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds per run")
    p.add_argument("--control-rate", type=float, default=400.0)
    p.add_argument("--workers", type=int, default=None, help="runs at a time (default: the CPUs)")
    p.add_argument("--address", default=None, help="a Ray cluster's address (default: a local instance)")
    p.add_argument("--timeout", type=float, default=None, metavar="S", help="a run's wall-time limit [s]")
    p.add_argument(
        "--plot-metrics", default=None, metavar="A,B", help="metrics to plot (default: 6 that vary)"
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="the table, summary and plots from DIR's runs; runs nothing",
    )
    p.add_argument("--out", required=True, metavar="DIR")


def plan_of(args) -> SweepPlan:
    """The plan the arguments describe (SweepError on malformed ones; ``validate`` checks the rest)."""
    fixed = []
    for item in args.set:
        if "=" not in item:
            raise SweepError(f"--set expects KEY=VALUE, got '{item}'")
        k, v = item.split("=", 1)
        fixed.append((k.strip(), v.strip()))
    if args.workers is not None and args.workers < 1:
        raise SweepError(f"--workers must be at least 1, got {args.workers}")
    if args.timeout is not None and not (args.timeout > 0):
        raise SweepError(f"--timeout must be positive, got {args.timeout}")
    grid, random = parse_grid(args.grid), parse_random(args.random)
    overlap = {k for k, _ in fixed} & (set(grid) | set(random))
    if overlap:
        raise SweepError(f"{sorted(overlap)[0]}: both fixed (--set) and swept")
    return SweepPlan(
        scenario=args.scenario,
        robot=args.robot,
        seeds=parse_seeds(args.seeds),
        fixed=fixed,
        grid=grid,
        random=random,
        samples=args.samples,
        sample_seed=args.sample_seed,
        duration=args.duration,
        control_rate=args.control_rate,
    )


def cmd_sweep(args, argv: list[str] | None = None) -> int:
    """Run the sweep the arguments describe; 0 once every run is in the table."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from pronghorn.sweep.engine import execute
    from pronghorn.sweep.report import main_metrics, write_plots, write_summary

    try:
        plan = plan_of(args)
        plan.validate()
    except SweepError as err:
        print(f"pronghorn: error: {err}", file=sys.stderr)
        return 2
    runs = plan.runs()
    out = Path(args.out)
    if args.report_only and not (out / "runs.jsonl").exists():
        print(f"pronghorn: error: --report-only: {out} has no runs (no runs.jsonl)", file=sys.stderr)
        return 2
    workers = args.workers or (None if args.address else os.cpu_count() or 1)
    who = f"{workers} workers" if workers else "the cluster's workers"
    if args.report_only:
        from pronghorn.sweep.engine import SweepOutcome
        from pronghorn.sweep.table import Journal, write_table

        journal = Journal(out)
        outcome = SweepOutcome(rows=[journal.rows[r.run_id] for r in runs if r.run_id in journal.rows])
        write_table(out, outcome.rows)
    else:
        print(f"sweep: {plan.scenario}, {len(runs)} runs, {who} -> {out}", file=sys.stderr)
        outcome = execute(runs, out, workers=workers, address=args.address, timeout_s=args.timeout)
    meta = {
        "command": "pronghorn sweep " + shlex.join(argv if argv is not None else sys.argv[2:]),
        "scenario": plan.scenario,
        "robot": plan.robot,
        "runs": len(runs),
        "grid": plan.grid,
        "random": {k: str(d) for k, d in plan.random.items()},
        "random_keys": list(plan.random),
        "fixed_keys": [f"p.{k}" for k, _ in plan.fixed],
        "workers": workers,
        "wall_s": outcome.wall_s,
        "span_s": outcome.span_s,
        "ran": outcome.ran,
        "interrupted": outcome.interrupted,
    }
    (out / "sweep.json").write_text(json.dumps(meta, indent=2) + "\n")
    write_summary(out, outcome.rows, meta)
    wanted = args.plot_metrics.split(",") if args.plot_metrics else None
    write_plots(out, outcome.rows, [*plan.grid, *plan.random], main_metrics(outcome.rows, wanted))
    if outcome.interrupted:
        print(f"sweep: interrupted; {len(outcome.rows)} of {len(runs)} runs are in {out}", file=sys.stderr)
        return 130
    return 0
