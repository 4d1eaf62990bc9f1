"""``pronghorn_msgs`` as a ROS 2 interface package, generated from ``comm.messages.DEFINITIONS``.

The message definitions live once, in ``comm/messages.py`` (ROS 2 ``.msg`` syntax, registered in
rosbags' typestore for CDR). This writes them out as a package ``colcon build`` turns into C++ and
Python types (``rosidl_generate_interfaces``), so a ROS 2 node can talk to the robot with its own
types: ``msg/*.msg``, ``package.xml`` (format 3) and ``CMakeLists.txt``. The copy in the
repository (``ros/pronghorn_msgs``) is checked against a fresh generation by the tests.

    python -m pronghorn.comm.ros_package ros/pronghorn_msgs
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from pronghorn.comm.messages import DEFINITIONS, SCHEMA_VERSION

__all__ = ["PACKAGE", "files", "write_package", "dependencies"]

PACKAGE = "pronghorn_msgs"
_VERSION = "0.1.0"  # the package's own version (the messages' is SCHEMA_VERSION)
_DESCRIPTION = (
    f"pronghorn's operator commands and robot status (schema version {SCHEMA_VERSION}),"
    " generated from pronghorn.comm.messages"
)


def _ours() -> dict[str, str]:
    """{message name: definition} of the package's messages, in definition order."""
    prefix = f"{PACKAGE}/msg/"
    return {k[len(prefix) :]: v for k, v in DEFINITIONS.items() if k.startswith(prefix)}


def dependencies() -> list[str]:
    """The message packages the definitions use (besides this one), sorted."""
    deps = set()
    for text in _ours().values():
        for line in text.splitlines():
            field = line.split("#", 1)[0].split()
            if field and "/" in field[0]:
                deps.add(re.sub(r"\[.*\]$", "", field[0]).split("/")[0])
    deps.discard(PACKAGE)
    return sorted(deps)


def files() -> dict[str, str]:
    """{relative path: text} of the package."""
    msgs = _ours()
    deps = dependencies()
    out = {}
    banner = f"# Generated from pronghorn.comm.messages (schema version {SCHEMA_VERSION}): do not edit.\n"
    for name, text in msgs.items():
        out[f"msg/{name}.msg"] = banner + text
    dep_lines = "".join(f"  <depend>{d}</depend>\n" for d in deps)
    out["package.xml"] = f"""<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>{PACKAGE}</name>
  <version>{_VERSION}</version>
  <description>{_DESCRIPTION}</description>
  <maintainer email="pronghorn@example.org">pronghorn developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
{dep_lines}  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
"""
    msg_list = "".join(f'  "msg/{name}.msg"\n' for name in msgs)
    find = "".join(f"find_package({d} REQUIRED)\n" for d in deps)
    out["CMakeLists.txt"] = f"""{banner}cmake_minimum_required(VERSION 3.8)
project({PACKAGE})

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
{find}
rosidl_generate_interfaces(${{PROJECT_NAME}}
{msg_list}  DEPENDENCIES {" ".join(deps)}
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
"""
    return out


def write_package(dest) -> list[Path]:
    """Write the package under ``dest`` (created); returns the files written."""
    dest = Path(dest)
    written = []
    for rel, text in files().items():
        path = dest / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    return written


if __name__ == "__main__":  # pragma: no cover - the command line
    if len(sys.argv) != 2:
        sys.exit("usage: python -m pronghorn.comm.ros_package DEST")
    for p in write_package(sys.argv[1]):
        print(p)
