#!/usr/bin/env python3
"""Rerun the README's scenario table from ``pronghorn run`` metrics and write ``docs/results.md``.

``make results`` runs every scenario of ``SCENARIOS`` below for seeds 0-9 as one ``pronghorn
sweep`` (``pronghorn.sweep``: Ray tasks, ``--jobs`` at a time, each ``pronghorn run``'s code path;
the sweep's table and journal in ``OUT_DIR``, each run's metrics document also as
``OUT_DIR/SC_S.json``), then writes one table row per scenario from the metrics documents (the
contract of ``docs/SCENARIOS.md``): the seeds run, how many succeeded (``success``), how many fell
(``fell``), the min-max over seeds of the scenario's key metrics and of the tick's median and the
real-time factor. A run that raises, loses its worker or times out gets an error row with its
reason.

Figures in ``docs/results.md`` come only from these runs; nothing in it is written by hand.

    .venv/bin/python scripts/results.py                                  # everything, 2 jobs
    .venv/bin/python scripts/results.py --scenarios stand circle --seeds 0 1 --output /tmp/r.md
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# The scenarios of the README's table: extra `pronghorn run` arguments and the key metrics
# (dotted paths into the metrics file's "metrics"; a path to a dict of numbers shows each entry,
# a boolean or a dict of booleans shows how many seeds had it all true). A metric that a file
# lacks is left out of its range; one that no file has shows as "—".
LOCOMOTION = [
    "distance_m",
    "max_stance_slip_m",
    "est_pos_drift_m",
    "est_rot_err_max_rad",
    "max_base_tilt_rad",
    "qp_failures",
    "mu_est_min",
    "torque_clipped_ticks",
]
# the friction estimate on the ice (issue 17; mu_est_min is in LOCOMOTION)
FRICTION = ["mu_est_at_1s", "mu_est_err_at_1s", "mu_est_min_before_ice", "slip_detections"]
# the E-stop press and its force feedback (issue 20): the force fed back (the momentum
# observer's) and eq. 12's, against the simulated contact force after the feedback's filter
ESTOP = [
    "button_pressed",
    "press_time_s",
    "max_button_travel_m",
    "max_foot_force_n",
    "knee_crossings",
    "crossing_torque_step_nm",
    "feedback_err_rel",
    "feedback_err_mean_rel",
    "eq12_err_rel",
    "eq12_err_mean_rel",
    "max_device_force_n",
    "device_saturated_below_limit_ticks",
    "qp_failures",
]
SCENARIOS: dict[str, dict] = {
    "stand": {
        "args": ["--set", "stand.push_n=100", "--set", "stand.push_s=0.2"],
        "metrics": [
            "base_pos_err_max_m",
            "recovery_time_s",
            "base_pos_err_rms_m",
            "base_rot_err_rms_rad",
            "qp_failures",
        ],
    },
    "circle": {
        "args": [],
        "metrics": [
            "foot_pos_err_max_m",
            "foot_rot_err_max_rad",
            "base_pos_err_rms_m",
            "max_stance_slip_m",
            "qp_failures",
        ],
    },
    "prong": {
        "args": [],
        "metrics": [
            "contact_rank",
            "base_rot_excursion_rad",
            "base_rot_err_rms_rad",
            "fore_feet_pos_err_max_m",
            "prong_slip_max_m",
            "pyramid_violation_max_n",
            "qp_failures",
        ],
    },
    "prong2": {
        "args": [],
        "metrics": [
            "contact_rank",
            "base_rot_excursion_rad.pitch",
            "base_rot_err_rms_rad",
            "fore_feet_pos_err_max_m",
            "prong_slip_max_m",
            "qp_failures",
        ],
    },
    "walk": {"args": [], "metrics": LOCOMOTION},
    "trot": {"args": [], "metrics": [*LOCOMOTION, "yaw_err_rad"]},
    "slope": {"args": [], "metrics": ["climbed", *LOCOMOTION]},
    "bridge": {"args": [], "metrics": ["crossed", *LOCOMOTION, *FRICTION]},
    "bridge_ice01": {
        "scenario": "bridge",
        "args": ["--set", "bridge.friction=0.1"],
        "metrics": ["crossed", *LOCOMOTION, *FRICTION],
    },
    "trot_ice005": {
        "scenario": "trot",
        "args": ["--set", "sim.friction=0.05", "--duration", "8"],
        "metrics": ["stopped_upright", "grip_stopped", "mu_est_final", "max_base_tilt_rad", "distance_m"],
    },
    **{  # a 30° stance needs 0.577, past the 0.54 the default bound allows: the operator raises it
        f"slope{deg}{'_mu08' if mu else ''}{'_down' if down else ''}": {
            "scenario": "slope",
            "args": [
                *("--set", f"slope.deg={deg}"),
                *(("--set", "controller.mu=0.8") if mu else ()),
                *(("--set", "slope.descend=true") if down else ()),
            ],
            "metrics": ["climbed", "terrain_slope_err_deg", *LOCOMOTION],
        }
        for deg, mu in ((25, False), (30, False), (30, True))
        for down in (False, True)
    },
    "slope_trot": {
        "args": [],
        "metrics": ["climbed", "terrain_slope_err_deg", *LOCOMOTION],
    },
    "haptic": {
        "args": [],
        "metrics": [
            "force_fed_err_rel",
            "force_fed_mean_err_rel",
            "force_est_err_rel",
            "force_est_mean_err_rel",
            "max_foot_force_n",
            "max_device_force_n",
            "max_torque_step_nm",
            "qp_failures",
        ],
    },
    "estop": {"args": [], "metrics": ESTOP},
    # issue 20's grid of button heights (the default, 0.40 m, is `estop`)
    **{
        f"estop_h{h.replace('.', '')}": {
            "scenario": "estop",
            "args": ["--set", f"estop.height={h}"],
            "metrics": ESTOP,
        }
        for h in ("0.30", "0.35", "0.45", "0.50")
    },
    "push_box": {
        "args": [],
        "metrics": [
            "box_displacement_m",
            "prong_slip_max_m",
            "body_contacts",
            "max_torque_step_nm",
            "qp_failures",
        ],
    },
    "orca": {
        "args": [],
        "metrics": [
            "stages",
            "stage_times_s.button_pressed",
            "total_time_s",
            "max_button_travel_m",
            "thermal_max_c",
            "max_stance_slip_m",
            "qp_failures",
            "perception.wrong_detections",
            "perception.over_target",
            "perception.marker_error_max_m",
            "perception.normal_error_max_rad",
            "perception.render_per_frame_s",
            "perception.detect_per_frame_s",
            "torque_clipped_ticks",
            "max_torque_ratio",
            "mu_est_min_dry",
            "mu_est_on_ice_min",
            "mu_recovered_s",
        ],
    },
}
TIMING = [("timing.tick_us_median", "µs"), ("timing.real_time_factor", "×")]
# unit of a metric from the end of its name (docs/SCENARIOS.md: SI units, named by suffix)
UNITS = {
    "_m": "m",
    "_rad": "rad",
    "_s": "s",
    "_n": "N",
    "_nm": "N·m",
    "_mps": "m/s",
    "_c": "°C",
    "_deg": "°",
    "_rel": "(ratio)",
}
MISSING = "—"


@dataclass
class Run:
    """One ``pronghorn run``: its metrics document, or why there is none."""

    scenario: str
    seed: int
    doc: dict | None = None
    error: str | None = None  # exit status and the last line of stderr
    wall_s: float = 0.0


def pronghorn_command() -> list[str]:
    """The ``pronghorn`` entry point next to this interpreter (else ``python -m pronghorn.cli``)."""
    exe = Path(sys.executable).parent / "pronghorn"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "pronghorn.cli"]


def metrics_path(out_dir: Path, scenario: str, seed: int) -> Path:
    """Where the run of ``scenario`` with ``seed`` has its metrics file."""
    return out_dir / f"{scenario}_{seed}.json"


def split_args(args: list[str]) -> tuple[list[tuple[str, str]], float | None]:
    """A row's ``pronghorn run`` arguments (``--set K=V``, ``--duration S``) as (overrides, duration)."""
    overrides, duration = [], None
    it = iter(args)
    for a in it:
        if a == "--set":
            key, value = next(it).split("=", 1)
            overrides.append((key, value))
        elif a == "--duration":
            duration = float(next(it))
        else:
            raise ValueError(f"SCENARIOS: '{a}' is not --set or --duration")
    return overrides, duration


def sweep_runs(scenarios: list[str], seeds: list[int]) -> list[tuple[str, object]]:
    """(row, ``pronghorn.sweep`` run) for every row and seed."""
    from pronghorn.model import DEFAULT_ROBOT
    from pronghorn.sweep import SweepPlan

    out = []
    for key in scenarios:
        spec = SCENARIOS[key]
        overrides, duration = split_args(spec.get("args", []))
        plan = SweepPlan(
            spec.get("scenario", key), DEFAULT_ROBOT, list(seeds), fixed=overrides, duration=duration
        )
        plan.validate()
        out += [(key, r) for r in plan.runs()]
    return out


def run_all(scenarios: list[str], seeds: list[int], out_dir: Path, jobs: int, timeout_s: float) -> list[Run]:
    """Every row's seeds as one ``pronghorn sweep`` (Ray tasks, ``jobs`` at a time), from scratch.

    The sweep's journal is cleared first: the page's figures are this code's, never a previous
    run's. Each run's metrics document is also written as ``ROW_SEED.json`` (``table_from_dir``).
    """
    from pronghorn.sweep.engine import execute

    pairs = sweep_runs(scenarios, seeds)
    (out_dir / "runs.jsonl").unlink(missing_ok=True)
    for key, r in pairs:
        metrics_path(out_dir, key, r.seed).unlink(missing_ok=True)  # no stale file stands in for a run
    outcome = execute([r for _, r in pairs], out_dir, workers=jobs, timeout_s=timeout_s, log=sys.stdout)
    rows = {row["run_id"]: row for row in outcome.rows}
    runs = []
    for key, r in pairs:
        row = rows.get(r.run_id)
        if row is None:
            runs.append(Run(key, r.seed, error="not run (the sweep was interrupted)"))
        elif row.get("document") is not None:
            metrics_path(out_dir, key, r.seed).write_text(json.dumps(row["document"], indent=2))
            runs.append(Run(key, r.seed, doc=row["document"], wall_s=row["wall_s"]))
        else:
            runs.append(Run(key, r.seed, error=row["failure"], wall_s=row["wall_s"]))
    return runs


def last_line(text: str) -> str:
    """The last non-empty line (progress lines end in carriage returns), or a placeholder."""
    lines = [s.strip() for s in text.replace("\r", "\n").splitlines() if s.strip()]
    return lines[-1] if lines else "(no stderr)"


def load_run(out_dir: Path, scenario: str, seed: int, wall_s: float = 0.0) -> Run:
    """A run's outcome from its metrics file (an error when it is missing or unreadable)."""
    path = metrics_path(out_dir, scenario, seed)
    try:
        doc = json.loads(path.read_text())  # Python's json: "Infinity"/"NaN" are read
    except (OSError, ValueError) as e:
        return Run(scenario, seed, error=f"no metrics: {e}", wall_s=wall_s)
    return Run(scenario, seed, doc=doc, wall_s=wall_s)


def lookup(doc: dict, path: str):
    """The value at a dotted path in a metrics document (``metrics.`` implied), or None."""
    node = doc if path.startswith("timing.") else doc.get("metrics", {})
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def unit(path: str) -> str:
    """The unit of a metric from its name's suffix (the longest that matches), or ''."""
    for name in reversed(path.split(".")):
        for suffix in sorted(UNITS, key=len, reverse=True):
            if name.endswith(suffix):
                return UNITS[suffix]
    return ""


def fmt(x: float) -> str:
    """A number with 4 significant digits at most (integers as they are)."""
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, int):
        return str(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.4g}"


def value_range(values: list) -> str:
    """min–max of numbers (one value when equal; ``—`` when none)."""
    nums = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
    if not nums:
        return MISSING
    finite = [v for v in nums if not math.isnan(v)]
    if not finite:
        return "nan"
    lo, hi = min(finite), max(finite)
    text = fmt(lo) if fmt(lo) == fmt(hi) else f"{fmt(lo)}–{fmt(hi)}"
    if len(finite) < len(nums):
        text += f" ({len(nums) - len(finite)} nan)"
    return text


def summarize(path: str, docs: list[dict]) -> str:
    """One key metric over the runs: ``name [unit] min–max``, ``name k/n`` for booleans."""
    values = [lookup(d, path) for d in docs]
    present = [v for v in values if v is not None]
    missing = len(values) - len(present)
    label = f"`{path}`"
    if not present:
        return f"{label} {MISSING}"

    def all_true(v) -> bool | None:
        if isinstance(v, bool):
            return v
        if isinstance(v, dict) and v and all(isinstance(x, bool) for x in v.values()):
            return all(v.values())
        return None

    flags = [all_true(v) for v in present]
    if all(f is not None for f in flags):
        what = " (all true)" if any(isinstance(v, dict) for v in present) else ""
        text = f"{label}{what} {sum(flags)}/{len(present)}"
    elif all(isinstance(v, dict) for v in present):
        keys = list(dict.fromkeys(k for v in present for k in v))
        u = unit(path)
        parts = [f"{k} {value_range([v.get(k) for v in present])}" for k in keys]
        text = f"{label}{f' [{u}]' if u else ''} " + ", ".join(parts)
    else:
        u = unit(path)
        text = f"{label}{f' [{u}]' if u else ''} {value_range(present)}"
    if missing:
        text += f" ({missing} without it)"
    return text


def scenario_label(scenario: str) -> str:
    """The scenario with its extra arguments, as in the README's table."""
    spec = SCENARIOS.get(scenario, {})
    return f"`{shlex.join([spec.get('scenario', scenario), *spec.get('args', [])])}`"


def table(runs: list[Run], scenarios: list[str]) -> str:
    """The results table (markdown): a row per scenario, then a row per failed run."""
    lines = [
        "| scenario | seeds | succeeded | fell | key metrics (min–max over seeds; SI units) "
        "| tick median [µs] | real-time factor [×] |",
        "|---|---|---|---|---|---|---|",
    ]
    for sc in scenarios:
        mine = sorted((r for r in runs if r.scenario == sc), key=lambda r: r.seed)
        if not mine:
            continue
        docs = [r.doc for r in mine if r.doc is not None]
        seeds = [r.seed for r in mine]
        succeeded = sum(bool(d.get("success")) for d in docs)
        fell = sum(bool(d.get("fell")) for d in docs)
        keys = SCENARIOS.get(sc, {}).get("metrics", [])
        cells = "<br>".join(summarize(k, docs) for k in keys) if docs else MISSING
        timing = [value_range([lookup(d, k) for d in docs]) for k, _ in TIMING]
        errors = len(mine) - len(docs)
        run_seeds = f"{len(seeds)} ({seed_list(seeds)})"
        if errors:
            run_seeds += f", {errors} error{'s' if errors > 1 else ''}"
        lines.append(
            f"| {scenario_label(sc)} | {run_seeds} | {succeeded}/{len(seeds)} | {fell} | {cells} "
            f"| {timing[0]} | {timing[1]} |"
        )
        for r in mine:
            if r.error is not None:
                why = r.error.replace("|", "\\|")
                lines.append(f"| `{sc}` seed {r.seed} | error | — | — | {why} | — | — |")
    return "\n".join(lines) + "\n"


def seed_list(seeds: list[int]) -> str:
    """``0–9`` for a contiguous range, else the seeds."""
    s = sorted(seeds)
    if len(s) > 2 and s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}–{s[-1]}"
    return ", ".join(str(x) for x in s)


def table_from_dir(out_dir: Path, scenarios: list[str], seeds: list[int]) -> str:
    """The table from metrics files already in ``out_dir`` (no simulation)."""
    runs = [load_run(Path(out_dir), sc, s) for sc in scenarios for s in seeds]
    return table(runs, scenarios)


def machine() -> str:
    """CPU count and model of this machine."""
    try:
        cpus = subprocess.run(["nproc"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        cpus = str(os.cpu_count())
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpus} cores ({model})"


def commit() -> str:
    """The git commit, with "+ uncommitted changes" when src/ or cpp/ differ from it."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "src", "cpp"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return f"{head} + uncommitted changes" if dirty else head


def document(runs: list[Run], scenarios: list[str], command: str, started: datetime.datetime) -> str:
    """The whole of ``docs/results.md``."""
    rates = sorted({d.get("control_rate_hz") for r in runs if (d := r.doc) is not None} - {None})
    wall = sum(r.wall_s for r in runs)
    return (
        "# Scenario results\n\n"
        "Generated by `make results` (`scripts/results.py`) from the metrics files of `pronghorn run`\n"
        "(the contract in `docs/SCENARIOS.md`); do not edit by hand.\n\n"
        f"- machine: {machine()}\n"
        f"- date: {started.strftime('%Y-%m-%d %H:%M %Z').strip()}\n"
        f"- commit: {commit()}\n"
        f"- command: `{command}`\n"
        f"- control rate: {', '.join(fmt(x) + ' Hz' for x in rates) or MISSING}; "
        f"{len(runs)} runs, {wall:.0f} s of run time in all\n\n"
        "Success is each scenario's own criterion (`success` in its metrics file, see\n"
        "`docs/SCENARIOS.md`); timings depend on the machine and on what else ran at the same time.\n\n"
        + table(runs, scenarios)
    )


def main(argv: list[str] | None = None) -> int:
    """Run, then write the results page; exit 1 when a run errored, 0 otherwise."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), metavar="SC")
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(10)), metavar="N")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2)")
    ap.add_argument("--out-dir", type=Path, default=ROOT / "out" / "results", help="the metrics files")
    ap.add_argument("--output", type=Path, default=ROOT / "docs" / "results.md")
    ap.add_argument("--timeout", type=float, default=3600.0, help="per run [s] (default 3600)")
    args = ap.parse_args(argv)
    unknown = [s for s in args.scenarios if s not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenario(s) {', '.join(unknown)} (valid: {', '.join(SCENARIOS)})")
    if args.jobs < 1:
        ap.error("--jobs must be >= 1")
    args.out_dir.mkdir(parents=True, exist_ok=True)
    command = shlex.join(["scripts/results.py", *(sys.argv[1:] if argv is None else argv)])
    started = datetime.datetime.now().astimezone()
    t0 = time.perf_counter()
    runs = run_all(args.scenarios, args.seeds, args.out_dir, args.jobs, args.timeout)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(document(runs, args.scenarios, command, started))
    errors = sum(r.error is not None for r in runs)
    print(f"wrote {args.output}: {len(runs)} runs, {errors} errors, {time.perf_counter() - t0:.0f} s")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
