# Generated from pronghorn.comm.messages (schema version 2): do not edit.
uint32 schema_version
string client
string lease
uint64 seq
std_msgs/Header header
# gait (argument: stand | static_walk | trot), mu (value), base_height (value), mission
# (argument: a mission name), pause, resume, lie_down, stand_up
string name
string argument
float64 value
