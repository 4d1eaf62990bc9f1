"""pronghorn: whole-body loco-manipulation control for legged robots with variable autonomy."""

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported: without a display, the robot's
# simulated cameras render offscreen through EGL (set MUJOCO_GL to choose another)
if not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
