"""Stale or missing sensor frames are safety faults (docs/RELIABILITY.md, "stale sensors").

The plant is paused (its frames stop advancing: the same stamp again) or killed (no frame at all)
under the robot program, on wall time with a clock the test drives: three stale frames in a row
give a category 1 stop, 25 ms without a fresh frame a category 0 stop (zero torque).
"""

import numpy as np
import pytest

from pronghorn.robot.node import NodeConfig
from pronghorn.scenarios.worlds import plant_of, simulated_node

PERIOD = 1.0 / 400.0


class Faulty:
    """A SimIO that can be paused (the last frame again) or killed (no frame) mid-run."""

    def __init__(self, io) -> None:
        self.io, self.mode, self.last = io, "ok", None

    def read(self):
        if self.mode == "ok":
            self.last = self.io.read()
        return self.last if self.mode == "paused" else (None if self.mode == "killed" else self.last)

    def now(self) -> float:
        return self.io.now()

    def write(self, command) -> None:
        self.io.write(command)
        self.sent = command.tau


def _node():
    wall = {"t": 0.0}
    node = simulated_node(NodeConfig(seed=0), clock=lambda: wall["t"])
    plant = plant_of(node)
    plant.io.clock = lambda: wall["t"]  # the drivers stamp on the same clock, as on a robot
    faulty = Faulty(plant.io)
    node.loop.io = faulty
    return node, faulty, wall


def _run(node, wall, ticks):
    for _ in range(ticks):
        node.tick()
        wall["t"] += PERIOD


@pytest.mark.parametrize("fault", ["paused", "killed"])
def test_three_stale_frames_stop_category_1_and_25_ms_without_one_cut_the_torque(fault):
    node, faulty, wall = _node()
    _run(node, wall, 200)  # 0.5 s standing on fresh frames
    assert node.safety.state == "ok" and node.safety.stale_frames == 0
    faulty.mode = fault
    t_fault = wall["t"]
    _run(node, wall, 3)
    assert node.safety.estop == "cat1" and node.safety.stale_frames == 3
    _run(node, wall, 20)
    cat0 = next(e.time for e in node.safety.events if "category 0" in e.what)
    assert cat0 - t_fault == pytest.approx(0.025, abs=PERIOD + 1e-9)
    assert node.safety.state == "torque_off" and np.all(faulty.sent == 0.0)


def test_a_frame_older_than_two_periods_is_stale_on_wall_time():
    node, faulty, wall = _node()
    _run(node, wall, 40)
    plant_of(node).io.clock = lambda: wall["t"] - 3 * PERIOD  # frames arrive 7.5 ms late
    _run(node, wall, 2)
    assert node.safety.stale_frames == 2 and node.safety.state == "ok"  # two in a row: counted only
    plant_of(node).io.clock = lambda: wall["t"]
    _run(node, wall, 5)
    assert node.safety.state == "ok" and node.safety.stale_frames == 2
