import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering (tests/sim/test_cameras.py), before MuJoCo


import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pronghorn import _core  # noqa: E402
from pronghorn.control import core_model, make_controller  # noqa: E402
from pronghorn.model import load_robot  # noqa: E402
from pronghorn.planning.locomotion import LocomotionPlanner  # noqa: E402
from robot_process import free_port, start_robot  # noqa: E402


@pytest.fixture(scope="session")
def robot():
    return load_robot("anymal_c")


@pytest.fixture(scope="session")
def model(robot):
    return core_model(robot)


def standing(robot):
    """ANYmal C standing still at 0.54 m: (q, v)."""
    q = np.zeros(19)
    q[2], q[6] = 0.54, 1.0
    q[7:] = robot.q_stand
    return q, np.zeros(18)


def random_state(robot, rng, base_z=0.55):
    q = np.zeros(19)
    q[0:3] = [0.1, -0.2, base_z] + 0.05 * rng.standard_normal(3)
    quat = rng.standard_normal(4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = robot.q_stand + 0.3 * rng.standard_normal(12)
    v = rng.standard_normal(18)
    return q, v


@pytest.fixture
def planner(robot):
    """A locomotion planner for ANYmal C standing at 0.54 m, with a fresh controller."""
    kin = _core.Kinematics(core_model(robot))
    q = np.zeros(19)
    q[2], q[6] = 0.54, 1.0
    q[7:] = robot.q_stand
    return LocomotionPlanner(robot, make_controller(robot), kin, q)


@pytest.fixture
def robot_process():
    """A ``pronghorn robot`` process on a free loopback port (40 s); yields its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = start_robot("--listen", endpoint, "--duration", "40")
    yield endpoint
    proc.terminate()
    proc.wait(timeout=10)
