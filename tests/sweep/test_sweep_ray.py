"""``pronghorn sweep`` on Ray: a 4-run sweep, a run that raises, one that times out, one whose
worker dies, an interrupted sweep and its resumption."""

import json
import os
import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq
import ray.cloudpickle

from pronghorn.runner import RunConfig, run
from pronghorn.sweep.engine import execute
from pronghorn.sweep.plan import Run, SweepPlan
from pronghorn.sweep.table import read_journal
from pronghorn.sweep.task import run_scenario

# the tasks below are this module's: Ray's workers cannot import a test module, so its functions
# travel by value
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

STAND = ("--duration", "0.5")


def _sweep(*args, out, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "pronghorn.cli", "sweep", *args, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_a_four_run_sweep_on_ray_gives_the_rows_pronghorn_run_gives(tmp_path):
    out = tmp_path / "sweep"
    p = _sweep("stand", "--seeds", "0-1", "--grid", "stand.push_n=50,120", *STAND, "--workers", "2", out=out)
    assert p.returncode == 0, p.stderr
    table = pq.read_table(out / "runs.parquet").to_pylist()
    assert len(table) == 4
    assert {(r["seed"], r["p.stand.push_n"]) for r in table} == {(0, 50), (1, 50), (0, 120), (1, 120)}
    assert all(r["status"] in ("ok", "failed") and r["wall_s"] > 0 for r in table)
    with open(out / "runs.csv") as f:
        assert len(f.read().strip().splitlines()) == 5  # a header and the 4 rows
    # the same code path as `pronghorn run`: the row's metrics are that run's
    doc = run(RunConfig("stand", duration=0.5, overrides=[("stand.push_n", "120")], seed=1)).document
    row = next(r for r in table if r["seed"] == 1 and r["p.stand.push_n"] == 120)
    assert row["success"] == doc["success"]
    for k in ("base_pos_err_max_m", "base_rot_err_rms_rad", "qp_relaxed"):
        assert row[f"m.{k}"] == doc["metrics"][k], k
    summary = (out / "summary.md").read_text()
    assert "stand.push_n=50 | 2 |" in summary and "95 % Wilson interval" in summary
    assert (out / "success_vs_stand_push_n.png").stat().st_size > 1000
    assert "sweep: 4/4 runs" in p.stderr  # progress with a count (not a terminal here)
    assert "runs/min, ETA" in p.stderr


def _faulty(run: Run) -> dict:
    """Seed 0 runs, seed 1's run raises inside the scenario, seed 2 hangs, seed 3 kills its
    worker, seed 4's task itself raises."""
    if run.seed == 1:  # the real task's own catch, on a run no plan would let through
        row = run_scenario(Run("no_such_scenario", run.robot, run.seed, run.overrides, run.variant))
        return {**row, "run_id": run.run_id}
    if run.seed == 2:
        time.sleep(600)
    if run.seed == 3:
        os._exit(3)
    if run.seed == 4:
        raise RuntimeError("the task broke")
    return run_scenario(run)


def test_runs_that_raise_hang_or_crash_are_failed_rows_and_the_sweep_goes_on(tmp_path):
    runs = SweepPlan("stand", "anymal_c", [0, 1, 2, 3, 4], duration=0.5).runs()
    t0 = time.time()
    outcome = execute(runs, tmp_path, workers=2, timeout_s=20.0, task=_faulty)
    assert time.time() - t0 < 200
    rows = {r["seed"]: r for r in pq.read_table(tmp_path / "runs.parquet").to_pylist()}
    assert sorted(rows) == [0, 1, 2, 3, 4] and outcome.ran == 5
    assert rows[0]["status"] in ("ok", "failed") and "m.base_pos_err_max_m" in rows[0]
    assert rows[1]["status"] == "error" and "unknown scenario 'no_such_scenario'" in rows[1]["failure"]
    assert "Traceback" in rows[1]["traceback"]
    assert rows[2]["failure"] == "timed out after 20 s"
    assert rows[3]["status"] == "error" and "crashed" in rows[3]["failure"], rows[3]["failure"]
    assert rows[4]["status"] == "error" and "RuntimeError: the task broke" in rows[4]["failure"]
    assert not any(rows[s]["success"] for s in (1, 2, 3, 4))


def _slow(run: Run) -> dict:
    """A run of 3 s that does nothing but wait (the resume test needs time to interrupt in)."""
    from pronghorn.sweep.task import row_of

    t0 = time.time()
    time.sleep(3.0)
    doc = {"success": run.seed % 2 == 0, "metrics": {"value": float(run.seed)}, "sim_time_s": 1.0}
    return row_of(run, doc, time.time() - t0, t0)


def test_an_interrupted_sweep_leaves_a_valid_table_and_a_rerun_runs_only_the_missing_rows(tmp_path):
    out = tmp_path / "sweep"
    # the command line, interrupted (SIGINT, as Ctrl-C) once its first run is in
    p = subprocess.Popen(
        [sys.executable, "-m", "pronghorn.cli", "sweep", "stand", "--seeds", "0-7", *STAND]
        + ["--workers", "1", "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
    )
    journal = out / "runs.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline and not (journal.exists() and journal.read_text().count("\n") >= 1):
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    first = pq.read_table(out / "runs.parquet").to_pylist()  # valid, and holds what finished
    assert 1 <= len(first) < 8
    assert "interrupted" in err
    # a crash mid-write leaves a torn line: it is skipped, and that run runs again
    with open(journal, "a") as f:
        f.write('{"run_id": "abc", "seed": ')
    assert len(read_journal(journal)) == len(first)
    # rerun: only the missing rows run
    p = _sweep("stand", "--seeds", "0-7", *STAND, "--workers", "2", out=out)
    assert p.returncode == 0, p.stderr
    assert f"{len(first)} runs already in the table, {8 - len(first)} to run" in p.stderr
    rows = pq.read_table(out / "runs.parquet").to_pylist()
    assert sorted(r["seed"] for r in rows) == list(range(8))
    kept = {r["run_id"]: r["started"] for r in first}
    assert all(r["started"] == kept[r["run_id"]] for r in rows if r["run_id"] in kept)  # not rerun
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["ran"] == 8 - len(first)


def test_the_engine_resumes_from_its_journal(tmp_path):
    plan = SweepPlan("stand", "anymal_c", [0, 1])
    first = execute(plan.runs(), tmp_path, workers=2, task=_slow)
    assert first.ran == 2
    wider = SweepPlan("stand", "anymal_c", [0, 1, 2, 3])
    second = execute(wider.runs(), tmp_path, workers=2, task=_slow)
    assert (second.ran, second.skipped) == (2, 2)
    assert len(pq.read_table(tmp_path / "runs.parquet")) == 4
    again = execute(wider.runs(), tmp_path, workers=2, task=_slow)
    assert (again.ran, again.skipped) == (0, 4)  # nothing to run: Ray is not even started


def _environment(run: Run) -> dict:
    """A row whose metrics say what the worker's environment holds."""
    from pronghorn.sweep.task import row_of

    env = {
        "omp_threads": float(os.environ.get("OMP_NUM_THREADS", "nan")),
        "mujoco_gl_egl": os.environ.get("MUJOCO_GL") == "egl",
    }
    return row_of(run, {"success": True, "metrics": env, "sim_time_s": 0.0}, 0.0, time.time())


def test_a_local_instances_workers_get_their_environment_and_the_callers_is_left_as_it_was(
    tmp_path, monkeypatch
):
    # the caller's: OMP_NUM_THREADS 4, MUJOCO_GL unset (the workers render offscreen: egl)
    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    runs = SweepPlan("stand", "anymal_c", [0, 1], duration=0.5).runs()
    execute(runs, tmp_path, workers=2, task=_environment)
    rows = pq.read_table(tmp_path / "runs.parquet").to_pylist()
    assert [r["m.omp_threads"] for r in rows] == [1.0, 1.0] and all(r["m.mujoco_gl_egl"] for r in rows)
    assert os.environ.get("OMP_NUM_THREADS") == "4" and "MUJOCO_GL" not in os.environ


def test_the_environment_is_restored_when_ray_init_raises(monkeypatch):
    from pronghorn.sweep.engine import _environment as environment

    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    try:
        with environment({"OMP_NUM_THREADS": "1", "MUJOCO_GL": "egl"}):
            assert os.environ["OMP_NUM_THREADS"] == "1" and os.environ["MUJOCO_GL"] == "egl"
            raise RuntimeError("ray.init failed")
    except RuntimeError:
        pass
    assert os.environ.get("OMP_NUM_THREADS") == "4" and "MUJOCO_GL" not in os.environ
