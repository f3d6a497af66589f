"""pid_controller_node: the PID controller as a ROS 2 node (shell over heli_core)."""
