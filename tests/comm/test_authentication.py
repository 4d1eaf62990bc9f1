"""The robot link with Zenoh user/password authentication: unauthenticated peers get nothing in.

The robot's Zenoh config holds a credentials dictionary; a console with the right user and
password connects, one with none or a wrong password cannot open a link, so none of its commands
(not even an E-stop) reaches the robot and it receives no status. (The web console's token is
tested in ``tests/console``.)
"""

import time

import pytest

from pronghorn.console import ConsoleClient
from robot_process import free_port, start_robot


def _config(path, endpoint_kind, endpoint, auth):
    path.write_text(
        f"{{ mode: 'peer', {endpoint_kind}: {{ endpoints: ['{endpoint}'] }},"
        f" scouting: {{ multicast: {{ enabled: false }} }},"
        f" transport: {{ auth: {{ usrpwd: {{ {auth} }} }} }} }}"
    )
    return str(path)


@pytest.fixture
def secured(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    creds = tmp_path / "credentials.txt"
    creds.write_text("operator:s3cret\n")
    robot_cfg = _config(
        tmp_path / "robot.json5",
        "listen",
        endpoint,
        f"user: 'robot', password: 'r0bot', dictionary_file: '{creds}'",
    )
    proc = start_robot("--zenoh-config", robot_cfg, "--duration", "30")
    yield tmp_path, endpoint
    proc.terminate()
    proc.wait(timeout=10)


def test_only_authenticated_consoles_reach_the_robot(secured):
    tmp, endpoint = secured
    good = ConsoleClient(
        "operator",
        config=_config(tmp / "good.json5", "connect", endpoint, "user: 'operator', password: 's3cret'"),
    )
    wrong = ConsoleClient(
        "wrong",
        config=_config(tmp / "wrong.json5", "connect", endpoint, "user: 'operator', password: 'guess'"),
    )
    anonymous = ConsoleClient("anonymous", connect=[endpoint])
    try:
        assert good.status(timeout_s=5.0)["safety"] == "ok"
        good.acquire()
        before = good.status()
        for intruder in (wrong, anonymous):
            with pytest.raises(TimeoutError):
                intruder.status(timeout_s=1.0)
            for _ in range(5):
                intruder.estop(0)
                intruder.velocity(0.3)
        time.sleep(0.5)
        after = good.status()
        assert after["estop"] == "none" and after["safety"] == "ok"
        assert after["rejected"] == before["rejected"]  # nothing arrived to be rejected
        assert after["lease_holder"] == "operator"
    finally:
        for c in (anonymous, wrong, good):
            c.close()
