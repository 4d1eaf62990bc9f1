"""The sweep's results on disk: a journal appended per run, and the table written from it.

``runs.jsonl`` gets one line per finished run, flushed and synced as it arrives, so a crash or a
Ctrl-C loses at most the runs still in flight (a torn last line is skipped on reading). The
table, ``runs.parquet`` (pyarrow) and ``runs.csv``, is rewritten from the journal, each file
written beside itself and renamed over the old one: a reader sees the old table or the new one,
never half of one.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import signal
import threading
from pathlib import Path

__all__ = ["Journal", "read_journal", "write_table"]

JOURNAL_ONLY = ("document",)  # in the journal only (the metrics document, nested)
FIRST = ["run_id", "scenario", "robot", "variant", "sample", "seed", "success", "fell", "status", "failure"]


class Journal:
    """``DIR/runs.jsonl``: the rows so far (``rows``), and ``append`` for a new one."""

    def __init__(self, out_dir: Path) -> None:
        self.path = Path(out_dir) / "runs.jsonl"
        self.rows: dict[str, dict] = read_journal(self.path)

    def append(self, row: dict) -> None:
        """One finished run, on disk and in ``rows`` before this returns.

        Ctrl-C and SIGTERM wait until both hold: an interrupt between the write and ``rows`` left a
        row on disk that the partial table lacked (a CI run: a journal of 2 rows, a table of 1).
        """
        line = json.dumps(row, default=_jsonable, allow_nan=True)
        with _signals_deferred():
            with open(self.path, "a") as f:
                f.write(line + "\n")
                f.flush()
                os.fsync(f.fileno())
            self.rows[row["run_id"]] = row


@contextlib.contextmanager
def _signals_deferred():
    """SIGINT and SIGTERM meanwhile are held, then raised to their handlers (main thread only).

    Python runs signal handlers in the main thread whichever thread the signal reached, so blocking
    it in one thread's mask does not hold it (Ray's driver has threads of its own).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: caught.append(signum)) for sig in _DEFERRED}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if caught:
            signal.raise_signal(caught[0])


_DEFERRED = (signal.SIGINT, signal.SIGTERM)


def read_journal(path: Path) -> dict[str, dict]:
    """{run id: row} of a journal (the last row of a run wins; unreadable lines are skipped)."""
    rows: dict[str, dict] = {}
    if not Path(path).exists():
        return rows
    with open(path) as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:  # the line a crash cut short
                continue
            if isinstance(row, dict) and "run_id" in row:
                rows[row["run_id"]] = row
    return rows


def write_table(out_dir: Path, rows: list[dict]) -> tuple[Path, Path]:
    """``runs.parquet`` and ``runs.csv`` in ``out_dir`` from ``rows`` (columns: the union of theirs)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    rows = [{k: v for k, v in r.items() if k not in JOURNAL_ONLY} for r in rows]
    columns = _columns(rows)
    data = {c: _column([r.get(c) for r in rows]) for c in columns}
    table = pa.table({c: pa.array(v, type=_type(v)) for c, v in data.items()})
    parquet, text = out_dir / "runs.parquet", out_dir / "runs.csv"
    tmp = parquet.with_suffix(f".parquet.{os.getpid()}.tmp")  # a reader in another process writes its own
    pq.write_table(table, tmp)
    os.replace(tmp, parquet)
    tmp = text.with_suffix(f".csv.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow(["" if r.get(c) is None else r.get(c) for c in columns])
    os.replace(tmp, text)
    return parquet, text


def _columns(rows: list[dict]) -> list[str]:
    seen = dict.fromkeys(c for c in FIRST if any(c in r for r in rows))
    for group in ("p.", "", "m."):
        for r in rows:
            for c in r:
                if c not in seen and (c.startswith(group) if group else not c.startswith(("p.", "m."))):
                    seen[c] = None
    tail = [c for c in ("traceback",) if c in seen]
    return [c for c in seen if c not in tail] + tail


def _column(values: list) -> list:
    """One type per column: numbers stay numbers (None as null), mixed columns become text."""
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {bool} or kinds <= {int} or kinds <= {int, float}:
        return values
    return [None if v is None else (json.dumps(v) if isinstance(v, list | dict) else str(v)) for v in values]


def _type(values: list):
    import pyarrow as pa

    kinds = {type(v) for v in values if v is not None}
    if not kinds:
        return pa.null()
    if kinds == {bool}:
        return pa.bool_()
    if kinds == {int}:
        return pa.int64()
    if kinds <= {int, float}:
        return pa.float64()
    return pa.string()


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item"):  # numpy scalars
        return value.item()
    return str(value)
