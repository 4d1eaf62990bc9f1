"""The robot program against ``pronghorn plant`` in its own process, over Zenoh (the seam on the wire).

The robot side runs with ``mujoco`` and ``pronghorn.sim`` blocked. Pausing the plant (SIGSTOP) or
killing it (SIGKILL) under the robot program is a stale-sensor fault: category 1 after 3 missing
frames, category 0 (zero torque) 25 ms after the last fresh one. In lockstep the robot first
allows ``stall_tolerance_s`` for a slow plant (the promise is on simulated time there); free-running
it allows nothing.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from robot_process import BLOCK_SIMULATOR, free_port, start_plant

CHILD = BLOCK_SIMULATOR + textwrap.dedent(
    """
    import json, os, signal, time
    import numpy as np
    from pronghorn.robot.node import NodeConfig, RobotNode
    from pronghorn.robot.remote import connect_plant

    endpoint, mode, fault, plant_pid = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    lockstep = mode == "lockstep"
    io, perception = connect_plant(endpoint, "pronghorn/anymal_c", 12, 400.0, lockstep)
    node = RobotNode(NodeConfig(), io, perception, clock=time.monotonic)
    stamps, ticks = [], []
    for _ in range(400):  # 1 s of simulated time, standing
        node.tick()
        stamps.append(node.loop.frame.stamp)
        ticks.append(time.monotonic())
    # what the robot knows before the fault, read without delay: the fault comes at once, while
    # the robot ticks at its pace (the statistics below took long enough under load once, before
    # the kill, that the last fresh frame was 25 ms old at the first tick after it: category 0 at
    # once, and no count of 3 stale frames)
    out = {"state": node.safety.state, "stale": node.safety.stale_frames,
           "before": [e.what for e in node.safety.events], "max_tau": float(np.abs(node.tau).max())}
    if fault != "none":
        os.kill(plant_pid, signal.SIGSTOP if fault == "pause" else signal.SIGKILL)
        t_fault = time.monotonic()
        while node.safety.state != "torque_off" and time.monotonic() - t_fault < 5.0:
            node.tick()
        events = {e.what: e.time - t_fault for e in node.safety.events}
        out.update(events=events, after=node.safety.state, tau_after=float(np.abs(node.tau).max()),
                   fault_after_last_tick_s=t_fault - ticks[-1])
    gaps = [b - a for a, b in zip(stamps, stamps[1:]) if b > a]
    out.update(plant_gap_max_s=max(gaps) if gaps else 0.0,
               robot_gap_max_s=float(np.max(np.diff(ticks))),
               robot_gap_median_s=float(np.median(np.diff(ticks))),
               latency_us=float(np.median(io.latency_s) * 1e6) if io.latency_s else None,
               mujoco="mujoco" in sys.modules)
    print("RESULT " + json.dumps(out), flush=True)
    io.close()
    """
)


def _robot(endpoint: str, mode: str, fault: str, plant: subprocess.Popen) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, endpoint, mode, fault, str(plant.pid)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
    assert out.returncode == 0 and lines, out.stderr[-3000:]
    return json.loads(lines[-1][len("RESULT ") :])


@pytest.fixture
def plant_factory():
    procs = []

    def start(*args):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        procs.append(start_plant("--listen", endpoint, *args))
        return endpoint, procs[-1]

    yield start
    for p in procs:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGCONT)
            p.kill()
        p.wait(timeout=20)


def test_the_robot_program_stands_on_a_plant_process_without_the_simulator(plant_factory):
    endpoint, plant = plant_factory()
    r = _robot(endpoint, "lockstep", "none", plant)
    assert not r["mujoco"]
    assert r["state"] == "ok" and r["stale"] == 0 and 0.0 < r["max_tau"] < 80.0
    assert r["latency_us"] is not None


@pytest.mark.parametrize("mode", ["lockstep", "free"])
@pytest.mark.parametrize("fault", ["pause", "kill"])
def test_a_paused_or_killed_plant_stops_the_robot(plant_factory, mode, fault):
    endpoint, plant = plant_factory(*([] if mode == "lockstep" else ["--free-running"]))
    r = _robot(endpoint, mode, fault, plant)
    # before the fault: standing, no stop. In lockstep no frame is ever stale; free-running, on
    # the wall clock, a scheduler stall of this loaded 2-core machine can make one frame older
    # than two periods, and it is counted (measured once in CI: 1 of 400): the promise is the
    # stop after 3 in a row, checked below on the fault itself
    # the plant's own frames, stamped at its clock, and the robot program's own ticks (its wall
    # clock): either further apart than the robot's 2-period tolerance is the host's doing
    late = max(r["plant_gap_max_s"], r["robot_gap_max_s"]) > 2 * 0.0025
    # (a stall, not a slow robot program: free-running, its ticks keep the plant's pace)
    assert mode == "lockstep" or r["robot_gap_median_s"] <= 1.2 * 0.0025, r["robot_gap_median_s"]
    if mode == "free" and late and (r["before"] or r["stale"] >= 3):
        # the free-running plant paces itself with time.sleep: on this shared VM a sleep wakes
        # 2.5-5 ms late 1 % of the time (measured, 2026-12-21), so its own frames came further
        # apart than the robot's 2-period tolerance before any fault, and the robot's stale-frame
        # stop rightly fired first; the robot process descheduled as long does the same (a CI
        # run counted 3 stale frames with the plant's gap under the tolerance). Not the robot
        # program's doing: skipped, with the figures.
        plant_ms, robot_ms = r["plant_gap_max_s"] * 1e3, r["robot_gap_max_s"] * 1e3
        why = f"the plant's frames {plant_ms:.1f} ms, the robot's ticks {robot_ms:.1f} ms apart"
        pytest.skip(f"host scheduling: {why}")
    assert r["state"] == "ok" and not r["before"], r["before"]
    assert r["stale"] == 0 if mode == "lockstep" else r["stale"] < 3, r["stale"]
    events = r["events"]
    cat0 = next(t for what, t in events.items() if "no fresh sensor frame" in what)
    cat1 = next((t for what, t in events.items() if "3 stale sensor frames in a row" in what), None)
    assert cat1 is not None, (events, r["fault_after_last_tick_s"])
    allowance = 0.5 if mode == "lockstep" else 0.0  # RemoteIO.stall_tolerance_s, lockstep only
    assert r["after"] == "torque_off" and r["tau_after"] == 0.0
    assert allowance <= cat1 <= allowance + 0.1, events
    # category 0 25 ms after the last fresh frame (one control period of margin for the tick)
    assert cat0 <= allowance + 0.025 + 0.0025 + 0.01, events


CAMERA_CHILD = BLOCK_SIMULATOR + textwrap.dedent(
    """
    import json
    import numpy as np
    from pronghorn.robot.remote import connect_plant
    from pronghorn.robot_io import JointCommand

    io, perception = connect_plant(sys.argv[1], "pronghorn/anymal_c", 12, 400.0, True)
    io.set_camera_rate("head", 4.0)
    shapes, stamps = [], []
    for _ in range(800):  # 2 s of simulated time (the robot's torques do not matter here)
        frame = io.read()
        if frame is None:
            continue
        for name, image in frame.images.items():
            shapes.append([name, list(image.pixels.shape), str(image.pixels.dtype)])
            stamps.append(image.stamp - frame.stamp)
        io.write(JointCommand(np.zeros(12)))
    print("RESULT " + json.dumps({"shapes": shapes, "lag": stamps, "markers": sorted(perception.registry),
                                  "mujoco": "mujoco" in sys.modules}), flush=True)
    io.close()
    """
)


def test_camera_frames_come_through_the_seam_when_asked(plant_factory):
    """The robot program asks for the head camera; its frames arrive with the sensor frames."""
    endpoint, plant = plant_factory("--world", "orca")
    out = subprocess.run(
        [sys.executable, "-c", CAMERA_CHILD, endpoint], capture_output=True, text=True, timeout=120
    )
    lines = [x for x in out.stdout.splitlines() if x.startswith("RESULT ")]
    assert out.returncode == 0 and lines, out.stderr[-3000:]
    r = json.loads(lines[-1][len("RESULT ") :])
    if not r["shapes"] and os.environ.get("CI") is None:
        pytest.skip("no camera frames: offscreen rendering unavailable here?")
    assert not r["mujoco"]
    assert r["markers"] == ["box", "bridge_end", "electrical_box", "estop_button"]
    assert 7 <= len(r["shapes"]) <= 9, r["shapes"]  # 4 Hz for 2 s
    assert all(s == ["head", [480, 640, 3], "uint8"] for s in r["shapes"])
    # each camera frame carries its own stamp, and arrives with the sensor frame of its instant or
    # one soon after (it is larger and comes on its own key): the robot looks its pose up by stamp
    assert all(-0.02 <= lag <= 0.0 for lag in r["lag"]), r["lag"]
