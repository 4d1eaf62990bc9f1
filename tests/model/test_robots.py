"""The shipped quadrupeds (issue 16): each loads, stands where its file says by inverse kinematics
(checked in MuJoCo's own kinematics), has its feet in role order, and scales the reference
robot's tunings by its size; a description whose legs or bodies cannot work is refused."""

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from pronghorn.model.description import ROBOTS, load_robot
from pronghorn.model.mjcf import robot_spec
from pronghorn.model.robot_file import RobotFileError, erd_file, load_robot_file, shipped_robots
from pronghorn.model.scaling import Similarity
from pronghorn.runner import build_params
from pronghorn.scenarios import get_scenario


def test_the_five_quadrupeds_ship():
    assert set(ROBOTS) >= {"anymal_b", "anymal_c", "go2", "hyq", "solo12"}


@pytest.mark.parametrize("name", ROBOTS)
def test_each_robot_stands_at_its_height_in_mujocos_kinematics(name):
    """The stand by IK (or as given): in MuJoCo, with the base level at the standing height, every
    foot sphere touches z = 0, one foot at each corner in role order (LF, LH, RF, RH roles)."""
    robot = load_robot(name)
    model = robot_spec(robot).compile()
    data = mujoco.MjData(model)
    data.qpos[:7] = [0.0, 0.0, robot.standing_height, 1.0, 0.0, 0.0, 0.0]
    for j, value in zip(robot.joint_names, robot.q_stand, strict=True):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = value
    mujoco.mj_kinematics(model, data)
    tol = 2e-3 if name == "anymal_c" else 1e-4  # anymal_c's posture is given, to 0.54 m in 0.5406
    corners = [(1, 1), (-1, 1), (1, -1), (-1, -1)]  # (fore, left) signs: left fore, left hind ...
    for foot, (sx, sy) in zip(robot.feet, corners, strict=True):
        g = model.geom(f"contact_{foot.name}").id
        assert abs(data.geom_xpos[g][2] - model.geom_size[g][0]) < tol, (foot.name, data.geom_xpos[g])
        assert np.sign(data.geom_xpos[g][0]) == sx and np.sign(data.geom_xpos[g][1]) == sy
    assert model.body_mass.sum() == pytest.approx(robot.mass, rel=1e-9)
    lo, hi = robot.position_limit
    assert ((robot.q_stand >= lo) & (robot.q_stand <= hi)).all()


def test_feet_are_sorted_into_role_order_whatever_the_joint_order():
    go2 = load_robot("go2")  # the URDF's legs: FL, FR, RL, RR
    assert go2.joint_names[3:6] == ("FR_hip_joint", "FR_thigh_joint", "FR_calf_joint")
    assert [f.parent_frame for f in go2.feet] == ["FL_foot", "RL_foot", "FR_foot", "RR_foot"]
    assert go2.fore == ("LF", "RF") and go2.hind == ("LH", "RH") and go2.manipulator == "LF"
    assert go2.leg_joints("LH") == [6, 7, 8] and go2.knee_joint("RF") == "FR_calf_joint"
    assert go2.side("RH") == -1.0 and go2.nq == 19


def test_a_urdf_without_limits_takes_the_files_and_hyqs_meshes_become_boxes(capsys):
    solo = load_robot("solo12")  # its URDF says 1000 N m: the file gives the actuator's 2.7
    assert np.all(solo.effort_limit == 2.7) and np.all(solo.velocity_limit == 30.0)
    m = robot_spec(solo).compile()
    assert np.allclose(m.actuator_ctrlrange[:, 1], 2.7)
    hyq = robot_spec(load_robot("hyq")).compile()  # COLLADA collision meshes MuJoCo cannot read
    boxes = [i for i in range(hyq.ngeom) if hyq.geom_type[i] == mujoco.mjtGeom.mjGEOM_BOX]
    assert len(boxes) == 9  # the trunk, and each leg's hip assembly and upper leg
    trunk = max(boxes, key=lambda i: hyq.geom_size[i][0])
    assert np.allclose(2 * hyq.geom_size[trunk], [1.2898, 0.5954, 0.3737], atol=1e-3)


def _doc(name: str) -> dict:
    doc = yaml.safe_load(shipped_robots()[name].read_text())
    return doc


def _write(tmp_path, doc: dict) -> Path:
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _refused(path) -> str:
    with pytest.raises(RobotFileError) as err:
        load_robot_file(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    return message


def test_a_standing_height_the_legs_cannot_reach_is_refused(tmp_path):
    doc = _doc("go2")
    doc["standing_height"] = 0.6  # legs of 0.21 + 0.21 m
    message = _refused(_write(tmp_path, doc))
    assert ": standing_height: the legs cannot stand the base at 0.600 m" in message
    doc = _doc("anymal_c")
    doc["standing_height"] = 0.45  # the given posture stands it at 0.54
    assert ": q_stand: stands the base at 0.541 m, not standing_height 0.450 m" in _refused(
        _write(tmp_path, doc)
    )


def _urdf_edited(tmp_path, edit) -> Path:
    text = erd_file("solo_description/robots/solo12.urdf").read_text()
    out = tmp_path / "solo12.urdf"
    out.write_text(edit(text))
    return out


def _link(text: str, link: str, edit) -> str:
    return re.sub(rf'<link name="{link}">.*?</link>', lambda m: edit(m.group(0)), text, count=1, flags=re.S)


@pytest.mark.parametrize(
    "edit, why",
    [
        (
            lambda t: _link(
                _link(t, "FL_LOWER_LEG", lambda s: re.sub(r'mass value="[^"]+"', 'mass value="0"', s)),
                "FL_FOOT",
                lambda s: re.sub(r'mass value="[^"]+"', 'mass value="0"', s),
            ),
            "the body on joint 'FL_KFE' has mass 0.0",
        ),
        (
            lambda t: _link(t, "FL_UPPER_LEG", lambda s: re.sub(r'ixx="[^"]+"', 'ixx="-0.01"', s)),
            "the body on joint 'FL_HFE' has a non-positive inertia",
        ),
    ],
    ids=["zero mass", "negative inertia"],
)
def test_bodies_without_mass_or_inertia_are_refused(tmp_path, edit, why):
    doc = _doc("solo12")
    doc["urdf"] = str(_urdf_edited(tmp_path, edit))
    message = _refused(_write(tmp_path, doc))
    assert f": urdf: {why}" in message, message


def test_the_reference_robots_defaults_are_unscaled_and_others_scale_by_froude():
    walk = get_scenario("walk")
    plain = build_params(walk, [])
    assert Similarity.of(load_robot("anymal_c")) == Similarity(1.0, 1.0)
    assert build_params(walk, [], load_robot("anymal_c")).as_dict() == plain.as_dict()
    go2 = load_robot("go2")
    s = Similarity.of(go2)
    assert s.size == round(go2.leg_length / 0.506, 2) == 0.56
    p = build_params(walk, [("walk.speed", "0.1")], go2)
    assert p["walk.period"] == pytest.approx(plain["walk.period"] * np.sqrt(0.56))
    assert p["walk.step_height"] == pytest.approx(plain["walk.step_height"] * 0.56)
    assert p["walk.distance"] == pytest.approx(plain["walk.distance"] * 0.56)
    assert p["controller.base_kp"] == pytest.approx(plain["controller.base_kp"] / 0.56)
    assert p["walk.speed"] == 0.1  # an override is taken as given
    assert p["walk.duty"] == plain["walk.duty"]  # dimensionless


def test_the_readmes_python_example_builds_a_controller_for_a_urdf_that_stands(tmp_path, monkeypatch):
    """The README's block, run as written on one's own copy of a URDF: the Go2's, by path."""
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    code = readme.split("<!-- api-example -->", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    assert len(code.strip().splitlines()) <= 20, "about 10 lines"
    doc = _doc("go2")
    doc["name"] = "my_quadruped"
    doc["urdf"] = str(erd_file("go2_description/urdf/go2.urdf"))  # a file path, not a shipped robot
    (tmp_path / "my_quadruped.yaml").write_text(yaml.safe_dump(doc))
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    q, _ = scope["sim"].state()
    q0 = scope["q"]
    assert np.linalg.norm(q[0:3] - q0[0:3]) < 1e-3  # stood still 2 s within 1 mm
    assert scope["ctrl"].status.name == "OK"


@pytest.mark.parametrize("name", ROBOTS)
def test_leg_reach_is_the_farthest_the_foot_gets_from_its_hip(name):
    """Against a sweep of the leg's knee over a full turn in Pinocchio's kinematics (no limits)."""
    import pinocchio as pin

    robot = load_robot(name)
    model = pin.buildModelFromUrdf(robot.urdf_path, pin.JointModelFreeFlyer())
    data = model.createData()
    foot = robot.feet[0]
    knee = model.idx_qs[model.getJointId(robot.knee_joint(foot.name))]
    far = 0.0
    for angle in np.linspace(-np.pi, np.pi, 3601):
        q = pin.neutral(model)
        q[knee] = angle
        pin.framesForwardKinematics(model, data, q)
        p = data.oMf[model.getFrameId(foot.parent_frame)].act(np.asarray(foot.offset))
        hip = data.oMi[model.getJointId(robot.legs[foot.name][1])].translation
        far = max(far, float(np.linalg.norm(p - hip)))
    assert robot.leg_reach[foot.name] == pytest.approx(far, abs=1e-4)
