# Generated from pronghorn.comm.messages (schema version 2): do not edit.
# A haptic device sample: handle pose (device frame: x forward, y left, z up) and buttons.
# Button 0 is engage (the foot follows only while it is held). seq increases by 1 per sample.
uint32 schema_version
uint32 seq
std_msgs/Header header
geometry_msgs/Pose pose
bool[] buttons
