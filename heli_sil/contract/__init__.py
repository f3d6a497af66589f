"""The graph's contract (no rclpy): what the nodes agree on and the rules they follow.

Holds the topology declared once (``graph``: topics, types, QoS, node declarations ->
``GraphSpec``), the plant's command rules (``commands``, ``ownership``), the controllers'
state intake (``intake``), the reference at each state (``reference_at_states``), the plant
node's sample loop, pacing and status (``plant_loop``), the persistent-run protocol
(``run_protocol``), a run's node parameters derived from its request (``run_params``), the
CDR bytes of the standard messages (``cdr``) and the rosbag2 MCAP layout the recorder writes
and the analysis reads (``rosbag``).

May import: heli_core. Not rclpy, and nothing above it.
"""
