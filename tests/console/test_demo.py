"""``make demo``'s interactive job (``scripts/demo.sh``): the robot node runs the ORCA mission on its
own, the web console watches it, and an operator takes over and hands it back through the page's API.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from robot_process import free_port

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "demo-token-123"


@pytest.fixture
def demo(tmp_path):
    port = free_port()
    env = dict(
        os.environ,
        VENV=str(Path(sys.executable).parents[1]),
        PORT=str(port),
        TOKEN=TOKEN,
        OUT=str(tmp_path),
        ENDPOINT=f"tcp/127.0.0.1:{free_port()}",
        DURATION="90",
    )
    proc = subprocess.Popen(
        ["bash", str(ROOT / "scripts" / "demo.sh")],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    yield f"http://127.0.0.1:{port}", proc, tmp_path
    os.killpg(proc.pid, signal.SIGTERM)
    proc.wait(timeout=30)


def _get(base: str, path: str) -> dict:
    with urllib.request.urlopen(f"{base}{path}?token={TOKEN}", timeout=5) as r:
        return json.loads(r.read())


def _post(base: str, body: dict) -> dict:
    req = urllib.request.Request(
        f"{base}/api/cmd?token={TOKEN}",
        data=json.dumps(body).encode(),
        headers={"Content-Type": "application/json"},
    )
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def _wait(base: str, predicate, timeout_s: float) -> dict:
    end, last = time.time() + timeout_s, {}
    while time.time() < end:
        try:
            last = _get(base, "/api/status")
            if last.get("connected", True) and "mission_step" in last and predicate(last):
                return last
        except OSError:
            pass
        time.sleep(0.3)
    raise AssertionError(f"status never matched; last: {last}")


def test_the_demo_runs_the_course_mission_and_an_operator_takes_over_and_hands_back(demo):
    base, proc, out = demo
    s = _wait(base, lambda s: s["mission"] == "orca" and "(running)" in s["mission_step"], 60)
    _wait(base, lambda s: not s["mission_step"].startswith("1/"), 30)  # it goes on by itself
    assert s["mode"] == "autonomous" and s["safety"] == "ok"
    _post(base, {"cmd": "acquire"})  # the operator takes over: the mission pauses
    s = _wait(base, lambda s: "(paused)" in s["mission_step"], 10)
    step = s["mission_step"].split()[0]
    _post(base, {"cmd": "release"})  # ... and hands it back: the same step resumes
    s = _wait(base, lambda s: "(running)" in s["mission_step"], 10)
    assert s["mission_step"].split()[0] == step and s["safety"] == "ok"
    assert (out / "orca_demo.mcap").exists()
