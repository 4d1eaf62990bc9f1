"""The console's link state: "stale" once the robot's last status is older than ``STALE_AFTER_S``.

The client stamps each status's arrival (monotonic clock); ``link()``, the web API's JSON and the
page show ``connected`` while it is fresh and ``stale`` (with its age) after half a second of
silence, keeping the frozen data on show, marked stale.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import threading
import time
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import pytest

from pronghorn.comm.messages import encode_status
from pronghorn.comm.session import keys, open_session
from pronghorn.console import ConsoleClient
from pronghorn.console.client import STALE_AFTER_S
from pronghorn.console.web import WebConsole
from robot_process import free_port

PREFIX = "pronghorn/link_test"  # no robot's prefix: nothing else publishes here
TOKEN = "link-test-token"
PAGE = Path(__file__).parents[2] / "src" / "pronghorn" / "console" / "static" / "index.html"
HARNESS = Path(__file__).with_name("render_page.js")


def _status_bytes(x: float = 0.5) -> bytes:
    return encode_status(12.0, mode="semi", gait="trot", mu=0.6, base_position=[x, 0.0, 0.5])


@pytest.fixture
def console():
    """A client listening on a free loopback port (no robot), its web console, and the endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    client = ConsoleClient("link-test", prefix=PREFIX, listen=[endpoint])
    web = WebConsole(client, token=TOKEN, port=0)
    web.start()  # (stop() waits for the serving thread)
    yield client, web, endpoint
    web.stop()
    client.close()


def test_the_link_is_stale_half_a_second_after_the_last_status(console):
    client, web, _ = console
    now = [100.0]
    client.clock = lambda: now[0]
    assert STALE_AFTER_S == 0.5
    assert client.link() == ("no robot yet", None)
    out = web.status()
    assert out["link"] == "no robot yet" and out["connected"] is False and out["age_s"] is None

    sample = SimpleNamespace(payload=SimpleNamespace(to_bytes=_status_bytes))
    for k in range(5):  # statuses at 8 Hz (times exact in binary), then silence
        now[0] = 100.0 + 0.125 * k
        client._on_status(sample)
    t_last = now[0]
    assert client.link() == ("connected", 0.0)
    for dt, state in ((0.25, "connected"), (0.5, "connected"), (0.515625, "stale"), (5.0, "stale")):
        now[0] = t_last + dt
        assert client.link() == (state, pytest.approx(dt)), dt
        out = web.status()
        assert out["link"] == state and out["connected"] is (state == "connected")
        assert out["age_s"] == pytest.approx(dt, abs=5e-4) and out["stale_after_s"] == STALE_AFTER_S  # [ms]
        assert out["mode"] == "semi" and out["base_position"] == [0.5, 0.0, 0.5]  # the frozen data, kept
    assert client.status()["gait"] == "trot"  # status() still gives the last one
    client._on_status(sample)  # the robot is back
    assert client.link() == ("connected", 0.0) and web.status()["connected"] is True


def test_a_robot_that_goes_silent_is_shown_stale_over_the_network(console):
    """A real Zenoh publisher at 10 Hz, then silence; read through the web console's HTTP API."""
    client, web, endpoint = console
    robot = open_session(connect=[endpoint])
    pub = robot.declare_publisher(keys(PREFIX)["state/status"])
    quiet = threading.Event()

    def publish() -> None:
        x = 0.0
        while not quiet.wait(0.1):
            x += 0.01
            pub.put(_status_bytes(x))

    beats = threading.Thread(target=publish, daemon=True)
    beats.start()
    try:
        client.wait_for(lambda s: True, timeout_s=5.0)
        get = urllib.request.Request(f"http://127.0.0.1:{web.port}/api/status", headers={"X-Token": TOKEN})

        def api() -> dict:
            with urllib.request.urlopen(get, timeout=5) as r:
                return json.loads(r.read())

        fresh = api()
        assert fresh["link"] == "connected" and fresh["connected"] is True and fresh["age_s"] < STALE_AFTER_S
        quiet.set()  # the robot dies
        beats.join()
        t_last = time.monotonic()
        time.sleep(STALE_AFTER_S + 0.3)
        assert client.link()[0] == "stale"
        stale = api()
        assert stale["link"] == "stale" and stale["connected"] is False
        assert STALE_AFTER_S + 0.2 <= stale["age_s"] < time.monotonic() - t_last + 0.5
        assert stale["base_position"][0] > 0.0  # the last data, frozen
    finally:
        quiet.set()
        robot.close()


def _render(status: dict) -> dict:
    run = subprocess.run(
        ["node", str(HARNESS), str(PAGE), json.dumps(status)], capture_output=True, text=True, timeout=30
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed (it runs the page's script)")
def test_the_page_shows_stale_with_the_age_and_marks_the_views(console):
    """The page's own script, fed the web API's JSON: the link pill and the views marked stale."""
    client, web, _ = console
    now = [10.0]
    client.clock = lambda: now[0]
    page = _render(web.status())  # no status yet
    assert page["conn"] == "no robot" and page["stale"] == []
    client._on_status(SimpleNamespace(payload=SimpleNamespace(to_bytes=_status_bytes)))
    now[0] += 0.2
    page = _render(web.status())
    assert page["conn"] == "connected" and "ok" in page["conn_class"].split()
    assert page["stale"] == [] and page["mode"] == "semi" and page["live"] >= 6
    now[0] += 1.0  # 1.2 s of silence
    page = _render(web.status())
    assert page["conn"] == "stale 1.2 s" and "warn" in page["conn_class"].split()
    assert "1.20 s ago (stale after 0.5 s)" in page["conn_title"]
    assert {"robot-view", "view3d-view", "map-view"} <= set(page["stale"])  # status, 3D, map
    assert len(page["stale"]) == page["live"]  # and the header's lease, safety and E-stop
    assert page["mode"] == "semi"  # the frozen data stays on show
    client._on_status(SimpleNamespace(payload=SimpleNamespace(to_bytes=_status_bytes)))
    page = _render(web.status())  # the robot is back: no longer stale
    assert page["conn"] == "connected" and page["stale"] == []
