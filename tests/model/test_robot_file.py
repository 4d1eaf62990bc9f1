"""Robot description files (``model.robot_file``): the shipped ANYmal C as it was, and wrong files
refused at load with one line naming the file and the key."""

import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from pronghorn.cli import main
from pronghorn.model import load_robot
from pronghorn.model.robot_file import RobotFileError, load_robot_file, shipped_robots

ANYMAL = shipped_robots()["anymal_c"]


def _limits_from_xml(urdf: str, names) -> tuple[np.ndarray, ...]:
    """The joints' <limit> read from the XML text: an independent check of Pinocchio's."""
    rows = []
    for n in names:
        m = re.search(rf'<joint\s+name="{n}".*?<limit\s+([^/]*)/>', urdf, re.S)
        a = {k: float(x) for k, x in re.findall(r'(\w+)="([^"]+)"', m.group(1))}
        rows.append((a["effort"], a["lower"], a["upper"], a["velocity"]))
    return tuple(np.array(c) for c in zip(*rows, strict=True))


def test_anymal_c_from_its_file_is_the_robot_it_was():
    d = load_robot("anymal_c")
    legs = ("LF", "LH", "RF", "RH")
    assert d.joint_names == tuple(f"{leg}_{j}" for leg in legs for j in ("HAA", "HFE", "KFE"))
    assert [c.name for c in d.feet] == list(legs) and all(c.offset == (0.0, 0.0, 0.0225) for c in d.feet)
    assert [c.name for c in d.prongs] == ["prong_left", "prong_right"]
    assert d.legs["LF"] == ("LF_HAA", "LF_HFE", "LF_KFE")
    eff, lo, hi, vel = _limits_from_xml(Path(d.urdf_path).read_text(), d.joint_names)
    assert np.array_equal(d.effort_limit, eff) and np.array_equal(d.velocity_limit, vel)
    assert np.array_equal(d.position_limit[0], lo) and np.array_equal(d.position_limit[1], hi)
    assert d.imu_offset == (0.2488, 0.00835, 0.04628)  # the URDF's imu_link joint origin
    assert [c.name for c in d.cameras] == ["head", "thermal"]
    R_BC, p_BC = d.camera_pose("head")  # the front wide-angle camera's optical frame, level
    assert np.allclose(R_BC, [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]) and np.allclose(p_BC, [0.513, 0, 0.01497])
    assert load_robot(str(ANYMAL)).joint_names == d.joint_names  # by path as well


def test_the_robots_command_lists_the_shipped_descriptions(capsys):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert (
        "anymal_c: 52.1 kg, legs 0.506 m (scale 1), stands at 0.54 m; 12 joints; feet LF, LH, RF, RH" in out
    )


def _edited(tmp_path, edit) -> Path:
    doc = yaml.safe_load(ANYMAL.read_text())
    edit(doc)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _set(key, value):
    return lambda d: d.__setitem__(key, value)


def _foot(i, key, value):
    return lambda d: d["feet"][i].__setitem__(key, value)


CASES = [
    ("unknown key", _set("colour", "red"), "colour", "unknown key"),
    ("missing key", lambda d: d.pop("imu_frame"), "imu_frame", "missing"),
    ("missing base frame", _set("base_frame", "torso"), "base_frame", "no frame 'torso'"),
    ("missing foot frame", _foot(0, "frame", "LF_FOOTX"), "feet[0].frame", "no frame"),
    ("2-joint leg", _foot(1, "frame", "LH_THIGH"), "feet.LH", "chain of 2 joints"),
    ("zero radius", _foot(2, "radius", 0.0), "feet[2].radius", "must be > 0"),
    ("short offset", _foot(3, "offset", [0, 0]), "feet[3].offset", "3 finite numbers"),
    ("unknown foot key", _foot(3, "stiffness", 1), "feet[3].stiffness", "unknown key"),
    ("three feet", lambda d: d["feet"].pop(), "feet", "4 feet"),
    ("short stand", _set("q_stand", [0.0] * 11), "q_stand", "12 finite numbers"),
    ("stand past limits", _set("q_stand", [9.0] * 12), "q_stand", "outside the joints' position limits"),
    ("missing URDF", _set("urdf", "missing.urdf"), "urdf", "no file"),
    (
        "camera kind",
        lambda d: d["cameras"][0].__setitem__("kind", "lidar"),
        "cameras[0].kind",
        "rgb or thermal",
    ),
    (
        "camera off the base",
        lambda d: d["cameras"][1].__setitem__("frame", "LF_FOOT"),
        "cameras[1].frame",
        "not on the base",
    ),
    ("bad name", _set("name", "two words"), "name", "must be a word"),
]


@pytest.mark.parametrize("edit, key, why", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_wrong_description_is_refused_naming_the_file_and_key(tmp_path, edit, key, why):
    path = _edited(tmp_path, edit)
    with pytest.raises(RobotFileError) as err:
        load_robot_file(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {key}: ") and why in message, message
    assert "\n" not in message


def test_an_unknown_robot_name_lists_the_shipped_ones():
    with pytest.raises(KeyError, match="anymal_c"):
        load_robot("spot")
