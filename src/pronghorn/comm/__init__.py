"""Communication: pronghorn's message schemas (CDR, ROS 2 types) and its Zenoh links."""
