# Generated from pronghorn.comm.messages (schema version 2): do not edit.
uint32 schema_version
std_msgs/Header header
string mode
# the gait running (or the one it changes to), and the gait a velocity command walks with
string gait
string walk_gait
# the controller's friction bound, and the robot's own conservative estimate of the ground's
float64 mu
float64 mu_estimate
string lease_holder
# none | cat0 | cat1 (latched)
string estop
# ok | stopping | sitting | torque_off | fallen
string safety
string mission
string mission_step
string[] warnings
uint32 accepted
uint32 rejected
uint32 ignored
float64[] base_position
float64[] base_velocity
float64 max_torque
uint32 deadline_misses
# the teleoperated foot: the manipulation mode's phase and its eq. 12 force estimate (world, N)
string teleop
float64[] foot_force
# the thermal camera's hottest pixel (NaN: no frame yet) [°C]
float64 thermal_max_c
