# Generated from pronghorn.comm.messages (schema version 2): do not edit.
uint32 schema_version
string client
string lease
uint64 seq
std_msgs/Header header
# autonomous | semi | teleop
string mode
