# Generated from pronghorn.comm.messages (schema version 2): do not edit.
uint32 schema_version
string client
string lease
uint64 seq
std_msgs/Header header
# base velocity in the base's yaw frame; dropped once older than expiry_s (sender's stamp)
float64 expiry_s
geometry_msgs/Twist twist
