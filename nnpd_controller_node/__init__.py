"""nnpd_controller_node: the NNPD controller as a ROS 2 node (shell over heli_core)."""
