"""``python -m pronghorn.model [ROBOT]``: print the path of the repaired URDF (for the C++ tests)."""

import sys

from pronghorn.model import load_robot

print(load_robot(sys.argv[1] if len(sys.argv) > 1 else "anymal_c").urdf_path)
