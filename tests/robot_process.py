"""Starting ``pronghorn robot`` processes for the tests that need the real network link."""

from __future__ import annotations

import socket
import subprocess
import sys


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_robot(*args: str) -> subprocess.Popen:
    """``pronghorn robot ARGS``, returned once it serves (its "pronghorn robot:" line is out)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "pronghorn.cli", "robot", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    line = proc.stdout.readline()
    while line and "pronghorn robot:" not in line:
        line = proc.stdout.readline()
    assert "pronghorn robot:" in line, line or f"the robot exited with {proc.wait()}"
    return proc
