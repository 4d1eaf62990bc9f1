# Generated from pronghorn.comm.messages (schema version 2): do not edit.
uint32 schema_version
string client
string lease
uint64 seq
std_msgs/Header header
# category 0: torque off now; category 1: controlled stop, sit, then torque off. Latched;
# reset = true (with the lease) clears it once heartbeats are fresh.
uint8 category
bool reset
