"""Missions: validation with reasons, a full run, pause on takeover and resume, timeouts."""

import sys
from pathlib import Path

import numpy as np
import pytest

from pronghorn.autonomy import MissionError, load_mission
from pronghorn.robot.node import NodeConfig
from pronghorn.scenarios.worlds import plant_of, simulated_node

sys.path.insert(0, str(Path(__file__).parents[1] / "safety"))
from test_safety import Operator, run  # noqa: E402


@pytest.mark.parametrize(
    "text, match",
    [
        ("steps: []", "non-empty"),
        ("steps:\n  - fly: 3", "unknown step 'fly'"),
        ("steps:\n  - walk: {distance: 100}", "not in"),
        ("steps:\n  - walk: {distance: .nan}", "not in"),
        ("steps:\n  - turn: {deg: abc}", "must be a number"),
        ("steps:\n  - gait: gallop", "unknown gait"),
        ("steps:\n  - {walk: {distance: 1}, turn: {deg: 9}}", "one kind per step"),
        ("on_failure: panic\nsteps:\n  - wait: 1", "on_failure"),
        ("steps: [", "not valid YAML"),
        ("geofence: {x: [1, 0], y: [0, 1]}\nsteps:\n  - wait: 1", "increasing"),
        ("geofence: {x: [0, 1]}\nsteps:\n  - wait: 1", "geofence needs"),
        ("on_link_lost: continue\nsteps:\n  - wait: 1", "needs a geofence"),
        ("on_link_lost: maybe\nsteps:\n  - wait: 1", "on_link_lost"),
        ("steps:\n  - prone_push: {strokes: 1.5}", "whole number"),
        ("steps:\n  - press: {}", "'marker'"),
        ("steps:\n  - approach: {marker: b}", "'standoff' must be a number"),
        ("steps:\n  - walk: 1", r"step 1 \(walk\): arguments are a mapping"),
        ("steps:\n  - stand: 1", r"step 1 \(stand\): takes no arguments"),
    ],
)
def test_bad_missions_are_refused_with_a_reason(text, match):
    with pytest.raises(MissionError, match=match):
        load_mission(text)


@pytest.mark.parametrize(
    "step, message",
    [
        (
            "walk: {distance: 1, sped: 0.3}",
            "step 2 (walk): unknown key 'sped' (valid: distance, speed, direction)",
        ),
        ("turn: {deg: 90, rat: 0.4}", "step 2 (turn): unknown key 'rat' (valid: deg, rate)"),
        ("mu: {value: 0.3, shift: 4}", "step 2 (mu): unknown key 'shift' (valid: value, shift_omega)"),
        ("gait: {nam: trot}", "step 2 (gait): unknown key 'nam' (valid: name, value)"),
        ("wait: {seconds: 1}", "step 2 (wait): unknown key 'seconds' (valid: value)"),
        ("stand: {height: 0.5}", "step 2 (stand): unknown key 'height' (valid: none)"),
        ("prone_push: {stroke: 1}", "step 2 (prone_push): unknown key 'stroke' (valid: strokes)"),
        ("inspect: {camera: thermal}", "step 2 (inspect): unknown key 'camera' (valid: none)"),
        (
            "approach: {marker: b, standof: 1}",
            "step 2 (approach): unknown key 'standof' (valid: marker, standoff, lateral, speed)",
        ),
        ("press: {marker: b, dpth: 0.01}", "step 2 (press): unknown key 'dpth' (valid: marker, depth)"),
        (
            "walk: {distance: 1, timeout: 9}",
            "step 2 (walk): unknown key 'timeout' (valid: distance, speed, direction; "
            "'timeout' goes beside 'walk', not in it)",
        ),
        (
            "walk: {distance: 1}\n    timout: 9",
            "step 2 (walk): unknown key 'timout' beside 'walk' (valid: timeout)",
        ),
    ],
)
def test_an_unknown_step_key_is_refused_naming_the_key_and_the_step(step, message):
    with pytest.raises(MissionError) as err:
        load_mission(f"steps:\n  - wait: 1\n  - {step}\n")
    assert str(err.value) == message


def test_an_unknown_top_level_key_is_refused():
    with pytest.raises(MissionError) as err:
        load_mission("name: m\non_falure: skip\nsteps:\n  - wait: 1\n")
    assert str(err.value) == (
        "unknown top-level key 'on_falure' (valid: name, on_failure, on_link_lost, geofence, steps)"
    )
    with pytest.raises(MissionError, match="unknown top-level key 'step'"):  # before 'no steps'
        load_mission("step:\n  - wait: 1\n")


def test_every_shipped_mission_and_the_generated_course_mission_load():
    from importlib.resources import files

    from pronghorn.autonomy.mission import mission_text
    from pronghorn.runner import build_params
    from pronghorn.scenarios.orca import Orca, course_mission

    shipped = sorted(
        p.name for p in files("pronghorn").joinpath("missions").iterdir() if p.name.endswith(".yaml")
    )
    assert {"orca.yaml", "square.yaml"} <= set(shipped)
    for name in shipped:
        assert load_mission(mission_text(name.removesuffix(".yaml"))).steps, name
    for over in (
        [],
        [("orca.turn_deg", "90"), ("orca.approach", "0.8")],
    ):  # the default course, a changed one
        mission = load_mission(course_mission(build_params(Orca(), over)))
        assert mission.name == "orca" and len(mission.steps) == 17  # (no `mu` step: issue 17)
    # the docstring's example: every step kind with its arguments
    import pronghorn.autonomy.mission as module

    example = module.__doc__.split("```yaml\n")[1].split("```")[0]
    assert {s.kind for s in load_mission(example).steps} == set(module.STEP_KINDS)


def _autonomous(node, mission="square"):
    op = Operator(node)
    op.acquire()
    op.send("action", name="mission", argument=mission)
    op.send("mode", mode="autonomous")
    node.tick()
    op.send("lease", op="release")  # the operator steps back: the mission runs
    node.tick()
    assert node.mission is not None and node.mission.state == "running", node.gate.last_reason
    return op


def watch(node, seconds: float, op: Operator) -> None:
    """Tick with the console watching (presence beats at 5 Hz, no lease)."""
    for i in range(int(round(seconds * 400))):
        if i % 80 == 0:
            op.send("lease", op="watch")
        node.tick()


def test_the_square_mission_runs_pauses_on_takeover_and_resumes():
    node = simulated_node(NodeConfig(seed=2))
    op = _autonomous(node)
    watch(node, 6.0, op)  # into the second side
    op.send("lease", op="acquire")  # an operator takes over: the mission pauses, the robot stops
    node.tick()
    op.lease = node.last_lease_reply[1]
    assert node.mission.state == "paused"
    step = node.mission.index
    run(node, 2.0, op)
    assert node.mission.index == step
    assert np.linalg.norm(node.status()["base_velocity"][:2]) < 0.1
    op.send("lease", op="release")  # handed back: the same step resumes
    op.lease = ""
    watch(node, 40.0, op)
    assert node.mission.state == "done", node.mission.log
    end = plant_of(node).sim.state()[0]
    assert np.linalg.norm(end[0:2]) < 0.15, end[0:2]  # back to the start of the square
    assert node.ctrl.mu == pytest.approx(0.3) and node.safety.state == "ok"
    assert any("paused" in e for e in node.mission.log) and any("resumed" in e for e in node.mission.log)


def test_a_step_that_times_out_aborts_the_mission(tmp_path):
    path = tmp_path / "slow.yaml"
    path.write_text("on_failure: abort\nsteps:\n  - walk: {distance: 5.0, speed: 0.3, }\n    timeout: 1.0\n")
    node = simulated_node(NodeConfig(seed=0))
    op = _autonomous(node, str(path))
    watch(node, 2.0, op)
    assert node.mission.state == "aborted" and "timed out" in node.mission.log[-1]
    assert np.all(node.mission.velocity == 0.0)


def test_leaving_the_geofence_aborts_the_mission_with_a_stop(tmp_path):
    path = tmp_path / "fenced.yaml"
    path.write_text(
        "geofence: {x: [-0.5, 0.4], y: [-0.5, 0.5]}\n"
        "steps:\n  - gait: trot\n  - walk: {distance: 2.0, speed: 0.3}\n"
    )
    node = simulated_node(NodeConfig(seed=0))
    op = _autonomous(node, str(path))
    watch(node, 5.0, op)
    assert node.mission.state == "aborted" and "geofence" in node.mission.log[-1]
    assert node.safety.estop == "cat1"
    assert plant_of(node).sim.state()[0][0] < 0.4 + 0.25  # stopped soon after the fence


@pytest.mark.parametrize("policy", ["stop", "continue"])
def test_a_mission_whose_console_goes_silent_follows_its_link_policy(tmp_path, policy):
    path = tmp_path / "walk.yaml"
    path.write_text(
        f"on_link_lost: {policy}\ngeofence: {{x: [-1, 3], y: [-1, 1]}}\n"
        "steps:\n  - gait: trot\n  - walk: {distance: 1.5, speed: 0.3}\n"
    )
    node = simulated_node(NodeConfig(seed=0))
    op = _autonomous(node, str(path))
    watch(node, 1.0, op)  # watched, then silent
    run(node, 2.0 + 1.0)  # past safety.link_timeout_s (2 s)
    if policy == "stop":
        assert node.mission.state == "aborted" and "link lost" in node.mission.log[-1]
        assert node.safety.state in ("stopping", "sitting") and node.safety.estop == "none"
    else:
        assert node.mission.state == "running" and node.safety.state == "ok"
        assert any("continuing inside the geofence" in e for e in node.mission.log)


def test_an_unknown_marker_is_refused_and_a_press_needs_a_world_with_one():
    node = simulated_node(NodeConfig(seed=0))
    with pytest.raises(ValueError, match="unknown marker"):
        node.start_press("estop_button")


def test_a_prone_push_whose_prongs_never_touch_fails_its_step_at_once():
    from types import SimpleNamespace

    from pronghorn.autonomy import MissionExecutor

    node = simulated_node(NodeConfig(seed=0))
    ex = MissionExecutor(load_mission("steps:\n  - prone_push: {strokes: 1}\n  - wait: 1"))
    ex.step(node, 0.0)  # the step starts: the node is asked to lie down and push
    assert node.prone.pending and node.prone.strokes_left == 1
    # the prone mode gave up (it stood up again without ever lying on the prongs)
    node.prone = SimpleNamespace(
        idle=True, active=False, pending=False, strokes_done=0, failed="prongs never touched"
    )
    ex.step(node, 0.1)
    assert ex.state == "aborted" and "prongs never touched" in ex.log[-1]
