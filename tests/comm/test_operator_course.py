"""The ORCA course driven by a scripted operator over the real console link (the paper's way).

``pronghorn robot --world orca`` runs in its own process, paced to twice wall time; the operator is a
``ConsoleClient`` on Zenoh loopback that steers by the simulated robot's true pose (``truth/odom``)
and the course map, as the paper's operator steered by the camera: velocity commands, gait and μ changes,
the prone push (actions ``push`` and ``stand_up``), and the E-stop press by haptic teleoperation
of the LF foot with the force fed back. The stages are the robot's, from its simulation
(``--stages``), never the operator's view.
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
import pytest

from pronghorn.autonomy.approach import wrap as _wrap  # the pose is (x, y, z, qx, qy, qz, qw)
from pronghorn.autonomy.approach import yaw_of as _yaw
from pronghorn.console import ConsoleClient
from pronghorn.runner import build_params
from pronghorn.scenarios.orca import STAGES, Orca, layout
from robot_process import free_port, start_plant, start_robot

sys.path.insert(0, __file__.rsplit("/", 2)[0] + "/scenarios")
from test_orca import SHORT  # noqa: E402

TOKEN = "operator-course"


# against a plant process the lockstep round trip (3.1-3.8 ms median here, Zenoh's Python
# ping-pong alone 0.5-0.9 ms) runs the course at 0.4x wall time: 374 s, `make test-long`
@pytest.fixture(params=["in_process", pytest.param("plant_process", marks=pytest.mark.long)])
def course_robot(request, tmp_path):
    """The robot on the course: simulated in its own process, or the robot program (``--io``)
    against a ``pronghorn plant`` process in lockstep; (robot endpoint, endpoints the operator
    sees, processes, stage files)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    stages = tmp_path / "stages.json"
    sets = [a for k, v in SHORT for a in ("--set", f"{k}={v}")]
    robot_args = ("--listen", endpoint, "--realtime", "2", "--duration", "600", "--no-cameras")
    robot_args += ("--token", TOKEN, "--stages", str(stages))
    procs, files, sees = [], [stages], [endpoint]
    if request.param == "in_process":
        procs.append(start_robot("--world", "orca", *robot_args, *sets))
    else:
        plant_endpoint = f"tcp/127.0.0.1:{free_port()}"
        plant_stages = tmp_path / "plant_stages.json"
        procs.append(
            start_plant("--world", "orca", "--listen", plant_endpoint, "--stages", str(plant_stages), *sets)
        )
        procs.append(start_robot("--io", plant_endpoint, *robot_args))
        files.append(plant_stages)
        sees.append(plant_endpoint)  # the truth and the scene are the plant's
    yield endpoint, sees, procs, files
    for proc in reversed(procs):
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=20)
    for f in files:
        if f.exists():
            print(f"{f.name}:", f.read_text())


class Operator:
    """Steers by what it sees: velocity commands at 20 Hz until a condition holds.

    Its eyes are the simulated robot's true pose (``truth/odom``), as a person's are the cameras
    and the site; the robot program publishes its estimate on ``odom`` and never sees the truth
    (the estimate drifts by centimetres over the course, enough to miss a 4 cm button).
    """

    def __init__(self, op: ConsoleClient) -> None:
        self.op = op

    def pose(self) -> np.ndarray:
        while self.op.true_pose is None:
            time.sleep(0.05)
        return self.op.true_pose.copy()

    def until(self, done, command, timeout_s: float, what: str) -> None:
        t0 = time.time()
        while time.time() - t0 < timeout_s:
            pose = self.pose()
            if done(pose):
                self.op.velocity(0.0, 0.0, 0.0)  # stop now (a dropped command would coast 0.5 s)
                return
            self.op.velocity(*command(pose))
            time.sleep(0.05)
        st = self.op.status()
        summary = {
            k: st[k] for k in ("mode", "gait", "safety", "accepted", "rejected", "ignored", "warnings")
        }
        raise AssertionError(
            f"{what}: not done in {timeout_s} s (pose {np.round(self.pose()[:3], 3)}, {summary})"
        )

    def along(self, heading: float, through, speed: float, done, timeout_s: float, what: str) -> None:
        """Walk along the line through ``through`` at ``heading`` (world), holding it."""
        d = np.array([math.cos(heading), math.sin(heading)])

        def command(pose):
            off = pose[0:2] - np.asarray(through)
            lateral = float(d[0] * off[1] - d[1] * off[0])  # left of the line
            return speed, float(np.clip(-1.0 * lateral, -0.05, 0.05)), _hold(pose, heading)

        self.until(done, command, timeout_s, what)

    def turn_to(self, heading: float, rate: float, timeout_s: float) -> None:
        self.until(
            lambda p: abs(_wrap(heading - _yaw(p))) < math.radians(3.0),
            lambda p: (0.0, 0.0, math.copysign(rate, _wrap(heading - _yaw(p)))),
            timeout_s,
            f"turn to {math.degrees(heading):.0f}°",
        )

    def settle(self, seconds: float) -> None:
        time.sleep(seconds)  # no commands: the robot stops and stands


def _hold(pose, heading: float) -> float:
    return float(np.clip(1.5 * _wrap(heading - _yaw(pose)), -0.3, 0.3))


def test_an_operator_drives_the_whole_course_over_the_console_link(course_robot):
    endpoint, sees, procs, stage_files = course_robot
    g = layout(build_params(Orca(), SHORT))
    op = ConsoleClient("operator", token=TOKEN, connect=sees)
    drive = Operator(op)
    try:
        assert op.status(timeout_s=10.0)["safety"] == "ok"
        op.acquire()
        # 1. to the side of the box, static walk
        op.action("gait", argument="static_walk")
        drive.along(0.0, (0, 0), 0.15, lambda p: p[0] >= g["approach"], 60, "to the box")
        drive.settle(3.0)
        print("operator: pushing from", np.round(drive.pose()[:3], 3))
        # 2. lie on the prongs, push the box away with the fore legs, stand up
        op.action("push", value=1)
        op.action("stand_up")
        op.wait_for(lambda s: s["base_position"][2] < 0.35, timeout_s=30)
        op.wait_for(lambda s: s["base_position"][2] > 0.48, timeout_s=60)
        drive.settle(1.0)
        # 3. turn to the corridor at a trot, step onto its centre line, climb the slope
        op.action("gait", argument="trot")
        drive.turn_to(math.pi / 2, 0.5, 30)
        drive.settle(2.0)
        op.action("gait", argument="static_walk")
        xc = g["corridor_x"]
        drive.until(
            lambda p: abs(xc - p[0]) < 0.02,
            lambda p: (0.0, float(np.clip(-(xc - p[0]), -0.08, 0.08)), _hold(p, math.pi / 2)),
            60,
            "onto the corridor",
        )
        top = g["platform_centre"][1]
        drive.along(math.pi / 2, (xc, 0.0), 0.1, lambda p: p[1] >= top, 120, "up the slope")
        drive.settle(2.0)
        # 4. turn at a trot on the platform, lower μ, cross the ice
        op.action("gait", argument="trot")
        drive.turn_to(0.0, 0.5, 30)
        drive.settle(2.0)
        op.action("gait", argument="static_walk")
        op.action("mu", value=0.2)  # the operator knows the ice: the robot's bound (it finds μ itself)
        print(f"operator: on the platform {np.round(drive.pose()[:3], 3)} (line y = {top:.3f})")
        # 2 cm closer than the autonomous press's standoff: the teleoperated foot's workspace ends
        # at the stretched leg (the mapping's reach bound), and in CI, 2 mm short of the stop, two
        # runs pressed the 10 mm latch only 7.3-7.4 mm in with the device pushed past the reach
        stop_x = g["panel_face"] - g["press_standoff"] + 0.02
        drive.along(0.0, (xc, top), 0.1, lambda p: p[0] >= stop_x, 120, "across the bridge")
        drive.settle(3.0)
        print(f"operator: at the panel {np.round(drive.pose()[:3], 3)} (stop at x = {stop_x:.3f})")
        # 5. haptic teleoperation of the LF foot: up to the button's height, then in until the
        # force comes back, hold, out; the operator knows the button is straight ahead
        op.mode("teleop")
        op.wait_for(lambda s: s["teleop"] == "manipulate", timeout_s=30)
        up = g["button_height"] - 0.11  # the lifted foot is ~0.11 m above the deck
        felt = _press(op, up)
        op.mode("semi")
        op.wait_for(lambda s: s["teleop"] == "stand", timeout_s=30)
        assert felt >= 1.0, felt  # the device felt the button (N, scaled 0.2)
        # the robot published its estimate, which drifted from the truth over the course
        drift = np.linalg.norm(op.base_pose[0:3] - op.true_pose[0:3])
        print(f"operator: estimate {drift * 1e3:.0f} mm from the truth at the end")
        assert drift > 1e-4
    finally:
        op.close()
    for proc in reversed(procs):  # the robot first, then the plant: each writes its stage file
        proc.terminate()
        proc.wait(timeout=30)
    doc = {}
    for f in stage_files:  # the plant's stages (its truth) and the robot program's safety figures
        doc.update(json.loads(f.read_text()))
    print(
        "operator-driven course:", doc["stage_times_s"], f"button {doc['max_button_travel_m'] * 1e3:.1f} mm"
    )
    assert doc["stages"] == dict.fromkeys(STAGES, True), doc
    assert doc["qp_failures"] == 0, doc.get("qp_failure_log")
    # no fall, no E-stop, no lost link, no deadline stop: the plant (in process or in lockstep)
    # waits for each tick, so the misses this shared machine causes are counted only
    print("deadline misses:", doc["deadline_misses"])
    assert not doc["safety_events"] and doc["safety"] == "ok", doc


def _press(op: ConsoleClient, up: float) -> float:
    """Move the device (base frame = foot displacement): up, forward until felt, hold, back."""

    def path(points, seconds):
        t0 = time.time()
        while (e := time.time() - t0) < seconds:
            a = min(e / seconds, 1.0)
            op.haptic(points[0] + a * (points[1] - points[0]))
            time.sleep(0.02)

    zero = np.zeros(3)
    raised = np.array([0.0, 0.0, up])
    path((zero, zero), 0.5)
    path((zero, raised), 3.0)
    # 4 cm/s forward until the button pushes back steadily (0.2 s over 2 N: a person does not
    # stop at a single jolt of a noisy force), then on until it pushes back as a latching button
    # does (3.4 N on the device, 17 N at the foot) or 3 cm more. The device may go past the leg's
    # reach (the mapping bounds the foot): on a loaded machine the foot lags the device, and in
    # CI a first version's 0.5 m cap ended a push 7.4 mm into the 10 mm latch.
    x, felt, firm = raised.copy(), 0.0, 0
    t0 = time.time()
    while x[0] < 0.8 and time.time() - t0 < 40 and firm < 10:
        x[0] += 0.04 * 0.02
        op.haptic(x)
        force = float(np.linalg.norm(op.force))
        felt, firm = max(felt, force), firm + 1 if force >= 2.0 else 0
        time.sleep(0.02)
    x_felt, end = x[0], x[0] + 0.03
    while x[0] < end and float(np.linalg.norm(op.force)) < 3.4:
        x[0] += 0.02 * 0.02
        op.haptic(x)
        felt = max(felt, float(np.linalg.norm(op.force)))
        time.sleep(0.02)
    print(
        f"operator: felt the button {x_felt * 100:.1f} cm forward, in to {x[0] * 100:.1f} cm ({felt:.1f} N)"
    )
    path((x, x), 1.5)
    path((x.copy(), zero), 3.0)
    op.haptic(zero, engaged=False)
    return felt
