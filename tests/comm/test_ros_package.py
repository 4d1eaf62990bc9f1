"""pronghorn_msgs as a ROS 2 interface package: generated from comm/messages.py, read back by rosbags."""

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pronghorn.comm.messages import DEFINITIONS, STATUS, decode_status, encode_status
from pronghorn.comm.ros_package import PACKAGE, dependencies, files, write_package

CHECKED_IN = Path(__file__).parents[2] / "ros" / PACKAGE


def test_the_checked_in_package_is_what_the_definitions_generate(tmp_path):
    write_package(tmp_path)
    fresh = {p.relative_to(tmp_path).as_posix(): p.read_text() for p in tmp_path.rglob("*") if p.is_file()}
    kept = {p.relative_to(CHECKED_IN).as_posix(): p.read_text() for p in CHECKED_IN.rglob("*") if p.is_file()}
    assert kept == fresh, "stale: python -m pronghorn.comm.ros_package ros/pronghorn_msgs"


def test_the_generated_msg_files_parse_back_to_the_definitions():
    out = files()
    ours = {k: v for k, v in DEFINITIONS.items() if k.startswith(f"{PACKAGE}/msg/")}
    expected = sorted(f"msg/{k.split('/')[-1]}.msg" for k in ours)
    assert sorted(p for p in out if p.startswith("msg/")) == expected
    for name, text in ours.items():
        generated = get_types_from_msg(out[f"msg/{name.split('/')[-1]}.msg"], name)
        assert generated == get_types_from_msg(text, name), name
        assert generated[name][1], name  # it has fields


def test_a_status_serialized_with_our_types_reads_back_with_the_generated_ones():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    for rel, text in files().items():
        if rel.startswith("msg/"):
            ts.register(get_types_from_msg(text, f"{PACKAGE}/msg/{Path(rel).stem}"))
    data = encode_status(12.5, mode="semi", gait="trot", walk_gait="trot", mu=0.6, mu_estimate=0.42)
    msg = ts.deserialize_cdr(data, STATUS)
    assert (msg.mode, msg.walk_gait, msg.mu_estimate) == ("semi", "trot", 0.42)
    assert decode_status(bytes(ts.serialize_cdr(msg, STATUS)))["mu_estimate"] == 0.42
    np.testing.assert_array_equal(msg.base_position, np.zeros(3))


def test_the_build_files_list_every_message_and_dependency():
    out = files()
    cmake = out["CMakeLists.txt"]
    listed = re.findall(r'"(msg/\w+\.msg)"', cmake)
    assert sorted(listed) == sorted(p for p in out if p.startswith("msg/"))
    assert dependencies() == ["geometry_msgs", "std_msgs"]
    for dep in dependencies():
        assert f"find_package({dep} REQUIRED)" in cmake
    pkg = ET.fromstring(out["package.xml"])
    assert pkg.get("format") == "3" and pkg.findtext("name") == PACKAGE
    assert {d.text for d in pkg.findall("depend")} == set(dependencies())
    assert pkg.findtext("member_of_group") == "rosidl_interface_packages"
    assert "rosidl_default_generators" in {d.text for d in pkg.findall("buildtool_depend")}
