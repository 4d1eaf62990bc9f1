"""The sweep's journal: a Ctrl-C during an append leaves the row both on disk and in memory."""

import os
import signal

import pytest

from pronghorn.sweep import table
from pronghorn.sweep.table import Journal, read_journal


@pytest.fixture
def ctrl_c_interrupts():
    """SIGINT raises KeyboardInterrupt meanwhile: a suite run as a background job (``cmd &``)
    inherits it ignored, and the test's own Ctrl-C would do nothing (measured: a clean-clone CI
    started with ``nohup ... &`` failed here, the same commit passed in the foreground)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_an_interrupt_during_an_append_waits_until_the_row_is_whole(tmp_path, monkeypatch, ctrl_c_interrupts):
    journal = Journal(tmp_path)
    real_fsync = os.fsync

    def fsync_interrupted(fd):  # Ctrl-C arrives between the write and the in-memory row
        os.kill(os.getpid(), signal.SIGINT)
        real_fsync(fd)

    monkeypatch.setattr(table.os, "fsync", fsync_interrupted)
    with pytest.raises(KeyboardInterrupt):
        journal.append({"run_id": "r1", "seed": 0})
    # the interrupt came after both: the partial table (from ``rows``) and the journal on disk agree
    assert set(journal.rows) == {"r1"} == set(read_journal(journal.path))
