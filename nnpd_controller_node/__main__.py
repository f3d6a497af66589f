"""python -m nnpd_controller_node."""

from nnpd_controller_node.node import console

console()
