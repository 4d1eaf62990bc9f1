"""The robot program runs with ``mujoco`` and ``pronghorn.sim`` not importable (an import blocker)."""

import subprocess
import sys
import textwrap

from robot_process import BLOCK_SIMULATOR

CHILD = BLOCK_SIMULATOR + textwrap.dedent(
    """
    import numpy as np
    from pronghorn.model import load_robot
    from pronghorn.robot.node import NodeConfig, RobotNode
    from pronghorn.robot_io import SensorFrame

    class StandingIO:
        # a robot standing still: encoders at the stand, the IMU feeling gravity
        def __init__(self, robot):
            self.t, self.q = 0.0, np.array(robot.q_stand, dtype=float)
            self.sent = []

        def read(self):
            z = np.zeros(len(self.q))
            return SensorFrame(self.t, self.q.copy(), z, z, np.zeros(3), np.array([0.0, 0.0, 9.81]))

        def now(self):
            return self.t

        def write(self, command):
            self.sent.append(command.tau)
            self.t += 0.0025

    io = StandingIO(load_robot("anymal_c"))
    node = RobotNode(NodeConfig(), io)
    for _ in range(200):
        node.tick()
    tau = np.array(io.sent)
    assert tau.shape == (200, 12) and np.all(np.isfinite(tau)), tau.shape
    assert "mujoco" not in sys.modules and not any(m.startswith("pronghorn.sim") for m in sys.modules)
    print("ok", node.safety.state, round(float(np.abs(tau).max()), 1))
    """
)


def test_the_robot_program_runs_without_the_simulator():
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("ok"), out.stdout
