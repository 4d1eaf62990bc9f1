"""The robot program's modes: walking, haptic teleoperation, lying prone, pressing, unfolding.

Each mode runs inside the ``ControlLoop``'s plan stage on a ``Body`` (the controller, kinematics,
planner and safety layer it acts through) and the estimated state; none reads the simulator.
"""
