"""The sweep's runs as Ray tasks: at most one per worker in flight, each row journaled as it lands.

Ray schedules the tasks (``num_cpus=1`` each, no retries: a run is deterministic, a crash would
crash again); this module only keeps ``workers`` of them in flight, so a task's time since its
submission is its running time and ``--timeout`` can be enforced from here (``ray.cancel`` with
``force``: the worker process is killed, whatever the run was doing). A run that raises, loses its
worker or times out becomes a failed row with its reason, and the sweep goes on.

Without ``address`` the command starts a local Ray instance with ``workers`` CPUs and stops it at
the end; with one it connects to that cluster (whose nodes need pronghorn installed) and keeps as
many runs in flight as the cluster has CPUs, or ``workers``.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from pronghorn.sweep.plan import Run
from pronghorn.sweep.table import Journal, write_table
from pronghorn.sweep.task import code_version, failed_row, run_scenario

__all__ = ["SweepOutcome", "execute"]

TABLE_EVERY_S = 5.0  # the table is rewritten from the journal at most this often (and at the end)
PROGRESS_EVERY_S = 10.0  # a progress line at least this often, also between finished runs


@dataclass
class SweepOutcome:
    """What ``execute`` did: the runs it ran now, those it found done, and the table's rows."""

    ran: int = 0
    skipped: int = 0
    rows: list[dict] = field(default_factory=list)
    interrupted: bool = False
    overhead_s: list[float] = field(default_factory=list)  # per run: Ray's time around the run
    wall_s: float = 0.0  # the whole call: Ray's start and stop included
    span_s: float = 0.0  # the first run's submission to the last run's row
    ray_start_s: float = 0.0  # ray.init
    ray_stop_s: float = 0.0  # ray.shutdown


def execute(
    runs: list[Run],
    out_dir: Path,
    workers: int | None = None,
    address: str | None = None,
    timeout_s: float | None = None,
    task=run_scenario,
    log=sys.stderr,
) -> SweepOutcome:
    """Run every run not yet in ``out_dir``'s journal; write the table. Ctrl-C: a valid partial table."""
    import ray

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    journal = Journal(out_dir)
    todo = [r for r in runs if r.run_id not in journal.rows]
    outcome = SweepOutcome(skipped=len(runs) - len(todo))
    progress = _Progress(len(todo), outcome.skipped, log)
    older = {journal.rows[r.run_id].get("code") for r in runs if r.run_id in journal.rows} - {code_version()}
    if older:  # a resumed sweep keeps its rows: say when they come from other code
        print(
            f"sweep: warning: rows in the table ran on code {', '.join(sorted(map(str, older)))}, "
            f"this is {code_version()}",
            file=log,
            flush=True,
        )
    t0 = time.time()
    if todo:
        started_here = address is None
        env = {"OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        # a local instance's workers inherit the environment its raylet starts with; a runtime_env
        # there made Ray start new workers for it instead of its prestarted ones (measured: the
        # first two tasks 1.19 s with it, 0.23 s without); a cluster's workers need one
        t_init = time.time()
        with _environment(env if started_here else {}):
            ray.init(
                address=address,
                num_cpus=workers if started_here else None,
                include_dashboard=False,
                log_to_driver=False,
                object_store_memory=200 * 1024**2 if started_here else None,
                runtime_env=None if started_here else {"env_vars": env},
            )
        outcome.ray_start_s = time.time() - t_init
        previous = _interrupt_on_signals()  # after ray.init: its core worker installs a SIGTERM handler
        try:
            slots = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
            remote = ray.remote(num_cpus=1, max_retries=0)(task)
            _loop(
                ray, remote, todo, slots, timeout_s, journal, out_dir, runs, progress, outcome, started_here
            )
        except KeyboardInterrupt:
            outcome.interrupted = True
        finally:
            t_stop = time.time()
            try:
                ray.shutdown()
            except KeyboardInterrupt:  # a second signal while Ray goes down: the table still follows
                outcome.interrupted = True
            outcome.ray_stop_s = time.time() - t_stop
            _restore(previous)
    outcome.rows = [journal.rows[r.run_id] for r in runs if r.run_id in journal.rows]
    write_table(out_dir, outcome.rows)
    outcome.wall_s = time.time() - t0
    progress.done(outcome)
    return outcome


@contextlib.contextmanager
def _environment(env: dict[str, str]):
    """``env`` set in this process's environment meanwhile (what processes started then inherit)."""
    before = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _interrupt_on_signals() -> dict | None:
    """SIGINT and SIGTERM stop the sweep as Ctrl-C does: with a valid partial table.

    From the main thread only; a background job's SIGINT, which its shell ignores, is taken back.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def stop(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, stop)
    return previous


def _restore(previous: dict | None) -> None:
    import signal

    for sig, handler in (previous or {}).items():
        signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def _loop(
    ray, remote, todo, slots, timeout_s, journal, out_dir, runs, progress, outcome, started_here
) -> None:
    pending = list(reversed(todo))  # popped from the end: plan order
    inflight: dict = {}  # ref -> (run, submitted at)
    first = last_table = time.time()
    try:
        while pending or inflight:
            while pending and len(inflight) < slots:
                run = pending.pop()
                inflight[remote.remote(run)] = (run, time.time())
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
            now = time.time()
            for ref in ready:
                run, submitted = inflight.pop(ref)
                row = _result(ray, ref, run, now - submitted)
                if "latency_s" in row:  # the task returned: Ray's share of its time
                    outcome.overhead_s.append(max(0.0, row["latency_s"] - row["wall_s"]))
                _land(journal, row, progress, outcome)
            if timeout_s is not None:
                for ref, (run, submitted) in list(inflight.items()):
                    if now - submitted > timeout_s:
                        ray.cancel(ref, force=True)
                        del inflight[ref]
                        row = failed_row(run, f"timed out after {timeout_s:g} s", now - submitted)
                        _land(journal, row, progress, outcome)
            if now - last_table > TABLE_EVERY_S:
                write_table(out_dir, [journal.rows[r.run_id] for r in runs if r.run_id in journal.rows])
                last_table = now
            progress.tick()
            outcome.span_s = time.time() - first
    finally:
        # Ctrl-C or an error of the sweep itself: the runs in flight are left to ray.shutdown, which
        # ends a local instance's workers (force-cancelling them here as well crashed Ray's core
        # worker once: "Tried to complete task that was not pending"); on a cluster, ask them to stop
        if not started_here:
            for ref in inflight:
                try:
                    ray.cancel(ref)
                except Exception:  # noqa: BLE001, S110 - the cluster may be going down with us
                    pass


def _result(ray, ref, run: Run, latency_s: float) -> dict:
    from ray.exceptions import RayTaskError, TaskCancelledError, WorkerCrashedError

    try:
        row = ray.get(ref)
    except RayTaskError as err:  # the task function itself raised (run_scenario catches the run's)
        cause = err.cause if getattr(err, "cause", None) is not None else err
        return failed_row(run, f"raised {type(cause).__name__}: {cause}", latency_s, str(err))
    except WorkerCrashedError as err:
        return failed_row(run, f"its worker crashed: {str(err).splitlines()[0]}", latency_s, str(err))
    except TaskCancelledError:
        return failed_row(run, "cancelled", latency_s)
    except Exception as err:  # noqa: BLE001 - any loss of the task (a node died, ...) is the run's row
        return failed_row(run, f"lost: {type(err).__name__}: {str(err).splitlines()[0]}", latency_s, str(err))
    row["latency_s"] = latency_s
    return row


def _land(journal: Journal, row: dict, progress, outcome: SweepOutcome) -> None:
    journal.append(row)
    outcome.ran += 1
    progress.finished(row)


class _Progress:
    """A count, a rate and an ETA: one line per finished run (rewritten in place on a terminal)."""

    def __init__(self, total: int, skipped: int, log) -> None:
        self.total, self.log, self.n, self.failed = total, log, 0, 0
        self.t0 = self.last = time.time()
        self.tty = hasattr(log, "isatty") and log.isatty()
        if skipped:
            print(f"sweep: {skipped} runs already in the table, {total} to run", file=log, flush=True)

    def finished(self, row: dict) -> None:
        self.n += 1
        self.failed += 0 if row.get("success") else 1
        self._print(f"{row['run_id']} seed {row['seed']}: {'ok' if row.get('success') else row['failure']}")

    def tick(self) -> None:
        if time.time() - self.last > PROGRESS_EVERY_S:
            self._print("")

    def _print(self, what: str) -> None:
        self.last = time.time()
        elapsed = self.last - self.t0
        rate = self.n / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.n) / rate if rate > 0 else math.inf
        line = (
            f"sweep: {self.n}/{self.total} runs ({self.failed} failed), {rate * 60:.1f} runs/min, "
            f"ETA {_duration(eta)}" + (f"  {what}" if what else "")
        )
        if self.tty:
            print("\r" + line[:160].ljust(160), end="", file=self.log, flush=True)
        else:
            print(line, file=self.log, flush=True)

    def done(self, outcome: SweepOutcome) -> None:
        end = "\n" if self.tty else ""
        state = "interrupted" if outcome.interrupted else "done"
        print(
            f"{end}sweep {state}: {outcome.ran} run now, {outcome.skipped} already done, "
            f"{sum(1 for r in outcome.rows if r.get('success'))}/{len(outcome.rows)} succeeded "
            f"in {_duration(outcome.wall_s)}",
            file=self.log,
            flush=True,
        )


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"
