"""One run of a sweep, in a worker: ``pronghorn run``'s code path, into one table row.

``run_scenario`` is what a Ray task executes: ``runner.run`` on the run's ``RunConfig``, the metrics
document of docs/SCENARIOS.md flattened into a row. A run that raises becomes a failed row with
its exception and traceback; the sweep's engine records timeouts and crashed workers the same way.
"""

from __future__ import annotations

import math
import os
import time
import traceback

from pronghorn.sweep.plan import Run

__all__ = ["code_version", "failed_row", "row_of", "run_scenario"]


def run_scenario(run: Run) -> dict:
    """Run ``run`` and return its row (never raises for the run's own errors)."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering (the course's thermal inspection)
    t0 = time.time()
    try:
        from pronghorn.runner import RunConfig
        from pronghorn.runner import run as run_one

        cfg = RunConfig(
            scenario=run.scenario,
            robot=run.robot,
            duration=run.duration,
            control_rate=run.control_rate,
            overrides=list(run.overrides),
            seed=run.seed,
        )
        doc = run_one(cfg).document
    except Exception as err:  # noqa: BLE001 - the run's failure is the row, the sweep goes on
        return failed_row(
            run, f"raised {type(err).__name__}: {err}", time.time() - t0, traceback.format_exc(), t0
        )
    return row_of(run, doc, time.time() - t0, t0)


def code_version() -> str:
    """The code a run ran: the git commit of pronghorn's checkout, else the installed version.

    ``+`` after the commit: src/ or cpp/ differ from it.
    """
    global _VERSION
    if _VERSION is None:
        import subprocess
        from importlib.metadata import PackageNotFoundError, version
        from pathlib import Path

        here = Path(__file__).resolve().parents[3]  # src/pronghorn/sweep/task.py -> the checkout
        try:
            head = subprocess.run(
                ["git", "-C", str(here), "rev-parse", "--short", "HEAD"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout.strip()
            dirty = subprocess.run(
                ["git", "-C", str(here), "status", "--porcelain", "--", "src", "cpp"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout.strip()
            _VERSION = head + ("+" if dirty else "")
        except (OSError, subprocess.CalledProcessError):
            try:
                _VERSION = version("pronghorn")
            except PackageNotFoundError:
                _VERSION = "unknown"
    return _VERSION


_VERSION: str | None = None


def _base(run: Run) -> dict:
    row = {
        "run_id": run.run_id,
        "code": code_version(),
        "scenario": run.scenario,
        "robot": run.robot,
        "seed": run.seed,
        "sample": run.sample,
        "variant": run.variant,
    }
    for key, value in run.params().items():
        row[f"p.{key}"] = _number(value)
    return row


def row_of(run: Run, doc: dict, wall_s: float, started: float) -> dict:
    """The row of a run that finished: its outcome, metrics (``m.NAME``) and why it failed.

    ``document`` is the run's whole metrics document (docs/SCENARIOS.md), as ``pronghorn run
    --metrics`` writes it; the journal keeps it, the table has its scalars.
    """
    row = _base(run)
    row.update(
        success=bool(doc["success"]),
        fell=bool(doc.get("fell", False)),
        status="ok" if doc["success"] else "failed",
        failure="" if doc["success"] else failure_reason(doc),
        traceback="",
        wall_s=float(wall_s),
        started=float(started),
        sim_time_s=float(doc.get("sim_time_s", math.nan)),
        real_time_factor=float(doc.get("timing", {}).get("real_time_factor", math.nan)),
    )
    for key, value in _flatten(doc.get("metrics", {})).items():
        row[f"m.{key}"] = value
    row["document"] = doc  # the whole metrics document: in the journal, not in the table
    return row


def failed_row(run: Run, reason: str, wall_s: float, tb: str = "", started: float = math.nan) -> dict:
    """The row of a run that gave no metrics: it raised, timed out or lost its worker."""
    row = _base(run)
    row.update(
        success=False,
        fell=False,
        status="error",
        failure=reason.splitlines()[0] if reason else "error",
        traceback=tb,
        wall_s=float(wall_s),
        started=float(started),
        sim_time_s=math.nan,
        real_time_factor=math.nan,
    )
    return row


def failure_reason(doc: dict) -> str:
    """Why a run that finished missed its targets, in one line, from its metrics document.

    A staged scenario (the course): the first stage not reached, the mission's state and its
    last log line; a fall; otherwise the metrics the scenario judges false.
    """
    m = doc.get("metrics", {})
    parts = []
    stages = m.get("stages")
    if isinstance(stages, dict) and not all(stages.values()):
        parts.append(f"stage {next(k for k, v in stages.items() if not v)} not reached")
    if doc.get("fell"):
        parts.append(f"fell at {doc.get('sim_time_s', math.nan):.1f} s")
    if m.get("mission_state") not in (None, "done"):
        log = m.get("mission_log") or []
        parts.append(f"mission {m['mission_state']}" + (f": {log[-1]}" if log else ""))
    events = m.get("safety_events") or []
    if events:
        parts.append(f"safety: {events[0]}")
    if not parts:
        false = [k for k, v in m.items() if v is False]
        parts.append("false: " + ", ".join(false) if false else "the scenario's targets not met")
    return "; ".join(str(p) for p in parts).replace("\n", " ")


def _flatten(metrics: dict, prefix: str = "") -> dict:
    """Scalars as they are, one level of dicts as ``a.b``; lists and deeper values as their length."""
    out = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and not prefix:
            out.update(_flatten(value, f"{name}."))
        elif isinstance(value, bool | int | float | str) or value is None:
            out[name] = value
        elif isinstance(value, list | tuple | dict):
            out[f"{name}.n"] = len(value)
    return out


def _number(text: str):
    """A parameter's value as a number where it is one (the table's columns are typed)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text
