# Generated from pronghorn.comm.messages (schema version 2): do not edit.
uint32 schema_version
string client
string lease
uint64 seq
std_msgs/Header header
# acquire | keepalive | release | takeover (lease: the current one, for keepalive/release) | watch
# (a console watching a mission without the lease: presence only, lease: the access token)
string op
