"""The operator's web console: a page served by ``pronghorn console``, a JSON API behind it.

The console process holds a ``ConsoleClient`` (the Zenoh link, the lease and its keepalives);
the browser talks only to this process, over HTTP on ``host:port``: ``GET /`` (the page),
``GET /api/status`` (the robot's latest status, the base's recent path for the map, and the link:
``link`` is ``connected``, ``stale`` once the last status is older than ``STALE_AFTER_S``, or
``no robot yet``; ``age_s`` is that status's age and ``connected`` is true only while it is fresh),
``GET /api/events`` (the same status, and the cameras' frames, pushed as Server-Sent Events:
``event: status`` at each status from the robot and at least every ``PUSH_IDLE_S`` while it is
silent, so a page sees ``stale`` as soon as the link does; ``event: camera`` with
``{"name", "png"}`` (base64) at each new frame), ``POST /api/cmd`` (``{"cmd": "acquire" |
"takeover" | "release" | "mode" | "gait" | "mu" | "base_height" | "velocity" | "estop" | "reset" |
"haptic", ...}``). Every request needs the console's
token (``?token=`` on the page, the ``X-Token`` header on the API); a wrong or missing token gets
401 and nothing is sent to the robot. Bad requests get 400 with a one-line reason.
"""

from __future__ import annotations

import base64
import collections
import hmac
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlparse

import numpy as np

from pronghorn.console.client import STALE_AFTER_S, ConsoleClient, LeaseRefused
from pronghorn.console.page import PAGE

__all__ = ["PUSH_IDLE_S", "WebConsole"]

PUSH_IDLE_S = 0.1  # the longest gap between two pushed statuses (while the robot is silent)


class WebConsole:
    """Serve the console page for ``client`` on ``host:port`` (``port`` 0: any free one)."""

    def __init__(self, client: ConsoleClient, token: str, host: str = "127.0.0.1", port: int = 8080) -> None:
        if len(token) < 8:
            raise ValueError("the web console's token must have at least 8 characters")
        self.client, self.token = client, token
        self.robot_name = client.k["state/status"].split("/")[1]
        self._kin = None
        self.path: collections.deque[tuple[float, float]] = collections.deque(maxlen=600)
        self.rejected = 0  # requests refused for a bad token
        self.streams = 0  # pages connected to /api/events now
        self._closing = threading.Event()
        handler = type("Handler", (_Handler,), {"console": self})
        self.httpd = ThreadingHTTPServer((host, port), handler)
        self.port = self.httpd.server_address[1]
        self.url = f"http://{host}:{self.port}/?token={token}"
        self._thread: threading.Thread | None = None

    # ---------------------------------------------------------------- API
    def status(self) -> dict:
        """The robot's status as JSON, with the base's recent path and the link's state and age."""
        link = {"stale_after_s": STALE_AFTER_S}
        try:
            s = self.client.status(timeout_s=0.5)
        except TimeoutError:
            link.update(connected=False, link="no robot yet", age_s=None)
            return {**link, "lease": bool(self.client.lease_id)}
        state, age = self.client.link()
        link.update(connected=state == "connected", link=state, age_s=round(age, 3))
        p = s["base_position"]
        if not self.path or np.hypot(p[0] - self.path[-1][0], p[1] - self.path[-1][1]) > 0.01:
            self.path.append((float(p[0]), float(p[1])))
        out = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in s.items()}
        out.update(**link, lease=bool(self.client.lease_id), client=self.client.name, path=list(self.path))
        out["haptic_force"] = [float(x) for x in self.client.force]
        out["skeleton"] = self.skeleton()
        out["thermal_max_c"] = None if not np.isfinite(out["thermal_max_c"]) else out["thermal_max_c"]
        return out

    def push(self, out) -> None:
        """Write Server-Sent Events to ``out`` until the console stops (or the write fails)."""
        sent: dict[str, bytes] = {}
        while not self._closing.is_set():
            event = json.dumps(_json_safe(self.status()), allow_nan=False)
            chunks = [f"event: status\ndata: {event}\n\n"]
            for name, frame in list(self.client.frames.items()):
                if sent.get(name) is not frame:
                    sent[name] = frame
                    data = json.dumps({"name": name, "png": base64.b64encode(frame).decode()})
                    chunks.append(f"event: camera\ndata: {data}\n\n")
            out.write("".join(chunks).encode())
            out.flush()
            self.client.wait_status(PUSH_IDLE_S)

    def skeleton(self) -> dict | None:
        """The robot in 3D for the page (world): torso corners, each leg's chain, the left feet.

        Each leg's joints (base first) and its foot from the joint states and odometry by the
        robot model's forward kinematics; None until both have arrived.
        """
        joints, pose = self.client.joints, self.client.base_pose
        if joints is None or pose is None:
            return None
        if self._kin is None:
            from pronghorn import _core
            from pronghorn.control import core_model
            from pronghorn.model import load_robot

            self._robot = load_robot(self.robot_name)
            self._kin = _core.Kinematics(core_model(self._robot))
        names, positions = joints
        q = np.zeros(7 + len(self._robot.joint_names))
        q[0:7] = pose
        index = {n: i for i, n in enumerate(names)}
        for k, n in enumerate(self._robot.joint_names):
            if n in index:
                q[7 + k] = positions[index[n]]
        self._kin.compute_motion(q, np.zeros(len(q) - 1))
        robot, kin = self._robot, self._kin
        around = (*robot.fore, *reversed(robot.hind))  # left fore, right fore, right hind, left hind
        legs = {
            leg: [kin.frame_pose(robot.joint_frame(j))[0].tolist() for j in robot.legs[leg]]
            + [kin.frame_pose(leg)[0].tolist()]
            for leg in around
        }
        p, R = self._kin.frame_pose("base")
        corners = [
            (np.asarray(p) + np.asarray(R) @ np.array([sx * 0.3, sy * 0.12, sz * 0.1])).tolist()
            for sx, sy, sz in (
                (1, 1, 1),
                (1, -1, 1),
                (-1, -1, 1),
                (-1, 1, 1),
                (1, 1, -1),
                (1, -1, -1),
                (-1, -1, -1),
                (-1, 1, -1),
            )
        ]
        left = [leg for leg in around if robot.side(leg) > 0]
        return {"legs": legs, "left": left, "torso": corners}

    def command(self, body: dict) -> dict:
        """Carry out one console request (ValueError with a reason when it is malformed)."""
        if not isinstance(body, dict) or not isinstance(body.get("cmd"), str):
            raise ValueError('expected {"cmd": ...}')
        cmd, c = body["cmd"], self.client
        if cmd in ("acquire", "takeover"):
            return {"lease": c.acquire(takeover=cmd == "takeover")}
        if cmd == "release":
            c.release()
        elif cmd == "mode":
            c.mode(str(body["mode"]))
        elif cmd == "gait":
            c.action("gait", argument=str(body["gait"]))
        elif cmd in ("mu", "base_height"):
            c.action(cmd, value=_finite(body["value"]))
        elif cmd == "velocity":
            v = [_finite(x) for x in body["velocity"]]
            if len(v) != 3:
                raise ValueError("velocity needs three values (vx, vy, wz)")
            c.velocity(*v)
        elif cmd == "estop":
            category = int(body["category"])
            if category not in (0, 1):
                raise ValueError("E-stop category must be 0 or 1")
            c.estop(category)
        elif cmd == "reset":
            c.reset()
        elif cmd == "mission":
            c.action("mission", argument=str(body["name"]))
        elif cmd in ("pause", "resume", "lie_down", "stand_up"):
            c.action(cmd)
        elif cmd == "push":  # lie down if standing, then push once with both fore legs
            c.action("push", value=1.0)
        elif cmd == "press":  # the target at a marker the robot's cameras see
            c.action("press", argument=str(body.get("marker", "estop_button")))
        elif cmd == "haptic":  # the foot widget: a device pose [m] relative to where it engaged
            p = [_finite(x) for x in body["position"]]
            if len(p) != 3 or max(abs(x) for x in p) > 0.3:
                raise ValueError("haptic position needs three values within ±0.3 m")
            c.haptic(p, engaged=bool(body.get("engaged", True)))
        else:
            raise ValueError(f"unknown command '{cmd}'")
        return {"ok": True}

    # ---------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Serve in a background thread."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop serving (the event streams end)."""
        self._closing.set()
        self.httpd.shutdown()
        self.httpd.server_close()


class _Handler(BaseHTTPRequestHandler):
    """The console's HTTP requests (``console``: the ``WebConsole``, set per server)."""

    console: WebConsole

    def log_message(self, *args) -> None:  # quiet
        pass

    def _authorized(self, query: dict) -> bool:
        given = self.headers.get("X-Token") or (query.get("token") or [""])[0]
        ok = hmac.compare_digest(given.encode(), self.console.token.encode())
        if not ok:
            self.console.rejected += 1
            self._send(401, {"error": "bad or missing token"})
        return ok

    def _send(self, code: int, body, kind: str = "application/json") -> None:
        if isinstance(body, bytes):
            data = body
        else:
            data = body.encode() if isinstance(body, str) else json.dumps(body).encode()
        self.send_response(code)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(data)

    def do_GET(self) -> None:
        url = urlparse(self.path)
        query = parse_qs(url.query)
        if not self._authorized(query):
            return
        if url.path == "/":
            self._send(200, PAGE, "text/html; charset=utf-8")
        elif url.path == "/api/status":
            self._send(200, self.console.status())
        elif url.path == "/api/events":
            self._stream()
        elif url.path == "/api/scene":
            try:
                self._send(200, self.console.client.scene(timeout_s=1.0))
            except TimeoutError as err:
                self._send(503, {"error": str(err)})
        elif url.path in ("/api/camera/rgb", "/api/camera/thermal"):
            frame = self.console.client.frames.get(url.path.rsplit("/", 1)[1])
            if frame is None:
                self._send(404, {"error": "no frame yet"})
            else:
                self._send(200, frame, "image/png")
        else:
            self._send(404, {"error": f"no such page '{url.path}'"})

    def _stream(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.console.streams += 1
        try:
            self.console.push(self.wfile)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the page went away
        finally:
            self.console.streams -= 1
            self.close_connection = True

    def do_POST(self) -> None:
        url = urlparse(self.path)
        if not self._authorized(parse_qs(url.query)):
            return
        if url.path != "/api/cmd":
            self._send(404, {"error": f"no such endpoint '{url.path}'"})
            return
        try:
            size = int(self.headers.get("Content-Length", "0"))
            if not 0 < size <= 4096:
                raise ValueError("request body must be 1 to 4096 bytes")
            body = json.loads(self.rfile.read(size))
            self._send(200, self.console.command(body))
        except (ValueError, KeyError, TypeError, LeaseRefused, TimeoutError) as err:
            self._send(400, {"error": str(err)})


def _json_safe(x):
    """``x`` with NaN and infinities as None (JSON has no NaN: the page's parser refuses it)."""
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def _finite(x) -> float:
    value = float(x)
    if not np.isfinite(value):
        raise ValueError("values must be finite")
    return value
