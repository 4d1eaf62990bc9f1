#!/usr/bin/env python3
"""The robots × scenarios table of issue 16: every shipped robot on the size-scaled scenarios.

``make results`` runs this after ``scripts/results.py``. For each shipped robot (``pronghorn
robots``) and seed 0-4 it runs, with ℓ the robot's leg length (hip flexion joint to foot at the
stand) and m its mass:

- ``stand``: pushed sideways for 0.2 s with 2 N per kg; target: no fall, back within 2 cm in 2 s
  (the scenario's success with ``recover_tol_m`` 0.02), 0 QP failures;
- ``circle``: the base on a circle of radius 0.1 ℓ over three legs; target: foot ≤ 5 mm per axis,
  base RMS ≤ 10 mm;
- ``walk`` (static): 6 ℓ forward; target: slip ≤ 2 cm (1 cm for a robot under 5 kg), EKF drift
  ≤ 3 % of the distance, 0 QP failures;
- ``trot``: 10 ℓ at 0.5 m/s·√(ℓ / 0.5 m), stop, turn 90°; target: yaw error ≤ 5°, no fall;
- ``slope``: up a 15° ramp; target: climbed;

then ``pronghorn bench controller --robot R`` once per robot, alone (case (a), four feet and the
base: target ≤ 3× the Pinocchio floor). It writes ``docs/robots.md``: a row per robot, each cell
the measured figures (min-max over seeds) and whether the target was met, computed here from the
metrics files, and puts the same table into the README (between its robots-table markers).
Nothing in either is written by hand.

    .venv/bin/python scripts/robots.py                         # everything, 2 jobs
    .venv/bin/python scripts/robots.py --robots go2 --seeds 0 --output /tmp/robots.md --readme ""
    .venv/bin/python scripts/robots.py --from-dir                 # the table again, from out/robots
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from readme_blocks import between_markers, span  # noqa: E402
from results import ROOT, commit, fmt, last_line, machine, pronghorn_command  # noqa: E402

SCENARIOS = ("stand", "circle", "walk", "trot", "slope")
LIGHT_KG = 5.0  # a robot this light walks with a 1 cm slip target (the solo12 figure)


def robot_facts(name: str) -> dict:
    """Leg length, mass and name of a shipped robot (from its description, by Pinocchio)."""
    from pronghorn.model import load_robot

    r = load_robot(name)
    return {"leg": r.leg_length, "mass": r.mass}


def scenario_args(scenario: str, facts: dict) -> list[str]:
    """The ``pronghorn run`` arguments of a scenario, sized by the robot's legs and mass."""
    leg, mass = facts["leg"], facts["mass"]
    sets = {
        "stand": {"stand.push_n": 2.0 * mass, "stand.push_s": 0.2, "stand.recover_tol_m": 0.02},
        "circle": {"circle.radius": 0.1 * leg},
        "walk": {"walk.distance": 6.0 * leg},
        "trot": {"trot.distance": 10.0 * leg, "trot.speed": 0.5 * math.sqrt(leg / 0.5), "trot.turn_deg": 90},
        "slope": {"slope.deg": 15},
    }[scenario]
    return [a for k, v in sets.items() for a in ("--set", f"{k}={v:.6g}")]


def run_one(robot: str, scenario: str, seed: int, facts: dict, out_dir: Path, timeout_s: float) -> dict:
    """One run: its metrics document, or ``{"error": ...}``."""
    path = out_dir / f"{robot}_{scenario}_{seed}.json"
    path.unlink(missing_ok=True)
    cmd = [*pronghorn_command(), "run", scenario, "--robot", robot, *scenario_args(scenario, facts)]
    cmd += ["--seed", str(seed), "--metrics", str(path)]
    try:
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout_s:g} s"}
    if p.returncode in (0, 1) and path.exists() and "Traceback" not in p.stderr:
        return json.loads(path.read_text())
    return {"error": f"exit {p.returncode}: {last_line(p.stderr)}"}


def bench(robot: str, out_dir: Path) -> dict:
    """``pronghorn bench controller --robot R``'s table (or ``{"error": ...}``)."""
    path = out_dir / f"{robot}_bench.json"
    cmd = [*pronghorn_command(), "bench", "controller", "--robot", robot, "--json", str(path)]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0 or not path.exists():
        return {"error": f"exit {p.returncode}: {last_line(p.stderr)}"}
    return json.loads(path.read_text())


def _m(doc: dict, key: str):
    return doc.get("metrics", {}).get(key)


def cell(scenario: str, docs: list[dict], facts: dict) -> tuple[str, bool]:
    """The figures of one robot on one scenario over its seeds, and whether the target was met."""
    errors = [d["error"] for d in docs if "error" in d]
    docs = [d for d in docs if "error" not in d]
    n = len(docs) + len(errors)
    ok_runs = sum(bool(d.get("success")) for d in docs)
    fell = sum(bool(d.get("fell")) for d in docs)
    qp = [_m(d, "qp_failures") for d in docs]
    head = f"{ok_runs}/{n} ok, {fell} fell"
    if scenario == "stand":
        text = f"{head}; max err {span([_m(d, 'base_pos_err_max_m') for d in docs], 1e3)} mm"
        met = ok_runs == n and not any(qp)
    elif scenario == "circle":
        foot = [max(_m(d, "foot_pos_err_max_m").values()) for d in docs]
        base = [_m(d, "base_pos_err_rms_m") for d in docs]
        text = f"{head}; foot ≤ {span(foot, 1e3)} mm/axis, base RMS {span(base, 1e3)} mm"
        met = ok_runs == n and max(foot, default=1) <= 0.005 and max(base, default=1) <= 0.010
    elif scenario == "walk":
        slip = [_m(d, "max_stance_slip_m") for d in docs]
        drift = [_m(d, "est_pos_drift_m") / max(_m(d, "distance_m"), 1e-9) for d in docs]
        limit = 0.01 if facts["mass"] < LIGHT_KG else 0.02
        text = f"{head}; slip {span(slip, 1e3)} mm, EKF drift {span(drift, 100, '.2g')} %"
        met = ok_runs == n and max(slip, default=1) <= limit and max(drift, default=1) <= 0.03 and not any(qp)
    elif scenario == "trot":
        yaw = [abs(_m(d, "yaw_err_rad")) for d in docs if _m(d, "yaw_err_rad") is not None]
        text = f"{head}; yaw err {span(yaw, 180 / math.pi, '.2g')}°"
        met = fell == 0 and len(yaw) == n and max(yaw, default=1) <= math.radians(5.0)
    else:
        climbed = sum(bool(_m(d, "climbed")) for d in docs)
        text = f"{head}; climbed {climbed}/{n}"
        met = climbed == n
    if errors:
        text += f"; {len(errors)} error(s): {errors[0]}"
        met = False
    return f"{text} — {'**met**' if met else '**not met**'}", met


def bench_cell(doc: dict) -> tuple[str, bool]:
    """Case (a)'s tick and its ratio to the Pinocchio floor."""
    if "error" in doc:
        return doc["error"], False
    a, floor = doc["cases"]["a_4feet_base"], doc["cases"]["floor_pinocchio_dynamics"]
    ratio = a["ratio_to_floor"]
    text = f"{fmt(a['median_us'])} µs, {ratio:.2f}× the floor ({fmt(floor['median_us'])} µs)"
    return f"{text} — {'**met**' if ratio <= 3.0 else '**not met**'}", ratio <= 3.0


def document(rows: dict, facts: dict, seeds: list[int], started, wall_s: float) -> str:
    """The whole of ``docs/robots.md``."""
    header = "| robot | ℓ [m] | mass [kg] | " + " | ".join(SCENARIOS) + " | core tick (a) |"
    lines = [header, "|" + "---|" * (len(SCENARIOS) + 4)]
    met_all = True
    for robot, cells in rows.items():
        f = facts[robot]
        met_all = met_all and all(m for _, m in cells)
        lines.append(
            f"| `{robot}` | {f['leg']:.3f} | {f['mass']:.1f} | " + " | ".join(t for t, _ in cells) + " |"
        )
    seed_text = f"{seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return (
        "# Robots × scenarios (issue 16)\n\n"
        "Generated by `make results` (`scripts/robots.py`) from `pronghorn run --robot R` metrics and\n"
        "`pronghorn bench controller --robot R`; do not edit by hand. Sizes scale with each robot's\n"
        "leg length ℓ and mass (the script's docstring has the runs and the targets).\n\n"
        f"- machine: {machine()}\n"
        f"- date: {started.strftime('%Y-%m-%d %H:%M %Z').strip()}\n"
        f"- commit: {commit()}\n"
        f"- seeds: {seed_text}; "
        + (
            f"{wall_s / 60:.1f} min of runs\n"
            if math.isfinite(wall_s)
            else "tabulated from the metrics files\n"
        )
        + f"- every target met: {'yes' if met_all else 'no'}\n\n"
        + "\n".join(lines)
        + "\n"
    )


def main(argv=None) -> int:
    """Run the table (see the module docstring); returns the exit status."""
    from pronghorn.model import ROBOTS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS))
    ap.add_argument("--seeds", nargs="+", type=int, default=list(range(5)))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out-dir", default=str(ROOT / "out" / "robots"))
    ap.add_argument("--output", default=str(ROOT / "docs" / "robots.md"))
    ap.add_argument("--timeout", type=float, default=900.0)
    ap.add_argument("--from-dir", action="store_true", help="tabulate the metrics in --out-dir (no runs)")
    ap.add_argument("--readme", default=str(ROOT / "README.md"), help="write the table there too ('' not)")
    args = ap.parse_args(argv)
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    started, t0 = datetime.datetime.now().astimezone(), time.perf_counter()
    facts = {r: robot_facts(r) for r in args.robots}
    jobs = [(r, s, seed) for r in args.robots for s in SCENARIOS for seed in args.seeds]
    if args.from_dir:  # the table from the metrics files already there (no simulation)
        docs = [_read(out_dir / f"{r}_{s}_{seed}.json") for r, s, seed in jobs]
    else:
        with ThreadPoolExecutor(args.jobs) as pool:
            docs = list(pool.map(lambda j: run_one(*j, facts[j[0]], out_dir, args.timeout), jobs))
    wall = time.perf_counter() - t0
    by: dict[tuple[str, str], list[dict]] = {}
    for (robot, scenario, _), doc in zip(jobs, docs, strict=True):
        by.setdefault((robot, scenario), []).append(doc)
    rows = {}
    for robot in args.robots:
        cells = [cell(s, by[(robot, s)], facts[robot]) for s in SCENARIOS]
        timing = _read(out_dir / f"{robot}_bench.json") if args.from_dir else bench(robot, out_dir)
        rows[robot] = [*cells, bench_cell(timing)]  # the bench alone: nothing else runs now
        print(f"{robot}: " + "; ".join(t for t, _ in rows[robot]), flush=True)
    if args.from_dir:  # the runs' own time: the newest metrics file's
        newest = max((out_dir / f"{r}_{sc}_{seed}.json" for r, sc, seed in jobs), key=_mtime)
        started = datetime.datetime.fromtimestamp(_mtime(newest)).astimezone()
        wall = float("nan")
    text = document(rows, facts, args.seeds, started, wall)
    Path(args.output).write_text(text)
    print(f"wrote {args.output}")
    if args.readme:
        _into_readme(Path(args.readme), text)
    return 0


def _mtime(path: Path) -> float:
    return path.stat().st_mtime if path.exists() else 0.0


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        return {"error": f"no metrics: {e}"}


README_MARKERS = ("<!-- robots-table: scripts/robots.py writes what follows -->", "<!-- /robots-table -->")


def _into_readme(readme: Path, text: str) -> None:
    """The generated table (the document less its title) between the README's markers."""
    table = text.split("\n", 2)[2].strip()  # without the "# ..." title
    body = between_markers(readme.read_text(), README_MARKERS, table)
    if body is None:
        print(f"{readme}: no robots-table markers, left as it is")
        return
    readme.write_text(body)
    print(f"wrote the table into {readme}")


if __name__ == "__main__":
    sys.exit(main())
