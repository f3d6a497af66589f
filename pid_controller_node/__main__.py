"""python -m pid_controller_node."""

from pid_controller_node.node import console

console()
