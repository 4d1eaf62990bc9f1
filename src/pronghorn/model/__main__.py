"""``python -m pronghorn.model [ROBOT]``: print the path of the repaired URDF (for the C++ tests)."""

import sys

from pronghorn.model.description import DEFAULT_ROBOT, load_robot

print(load_robot(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_ROBOT).urdf_path)
