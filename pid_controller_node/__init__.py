"""pid_controller_node: the LQR-based PID (heli_core.pid) as a ROS 2 node.

Holds its console script (``node``): the controller shell shared with the NNPD
(heli_sil.ros.controller_node; why it is shared is in docs/architecture.md, "Node shells") with
the PID law. May import: every layer of heli_sil and heli_core; not the other node packages.
"""
