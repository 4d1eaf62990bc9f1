"""Starting ``pronghorn robot`` processes for the tests that need the real network link."""

from __future__ import annotations

import socket
import subprocess
import sys

# the first lines of a child process that runs the robot program with the simulator and the
# scenarios not importable (``python -c BLOCK_SIMULATOR + code``)
BLOCK_SIMULATOR = """
import importlib.abc, sys

class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "mujoco" or name.startswith(("mujoco.", "pronghorn.sim", "pronghorn.scenarios")):
            raise ImportError(f"blocked: {name}")
        return None

sys.meta_path.insert(0, Blocker())
"""


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_robot(*args: str) -> subprocess.Popen:
    """``pronghorn robot ARGS``, returned once it serves (its "pronghorn robot:" line is out)."""
    return _start("robot", *args)


def start_plant(*args: str) -> subprocess.Popen:
    """``pronghorn plant ARGS``, returned once it serves (its "pronghorn plant:" line is out)."""
    return _start("plant", *args)


def _start(command: str, *args: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "pronghorn.cli", command, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    line = proc.stdout.readline()
    while line and f"pronghorn {command}:" not in line:
        line = proc.stdout.readline()
    assert f"pronghorn {command}:" in line, line or f"the {command} exited with {proc.wait()}"
    return proc
