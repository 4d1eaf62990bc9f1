"""The robot program: its control loop (``loop``), the node (``node``) and its Zenoh server."""
