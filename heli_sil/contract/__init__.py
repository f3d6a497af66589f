"""The graph's contract (no rclpy): what the nodes agree on and the rules they follow.

Holds the topology declared once (``graph``: topics, types, QoS, node declarations ->
``GraphSpec``), the nodes' pure parts: the plant's command rules (``commands``) and one
sample's step, pacing and status (``plant_loop``); a controller's answering rules
(``answering``), its samples (``controller_loop``: with ``intake``, ``ownership``,
``controller_diagnostics``); the recorder's subscriptions and bags (``recording``, ``rosbag``);
the live view's pairing (``reference_at_states``); the plant's account of a run
(``run_summary``); the persistent-run protocol (``run_protocol``, ``run_params``) and the CDR
bytes of the standard messages (``cdr``).

May import: heli_core. Not rclpy, and nothing above it.
"""
