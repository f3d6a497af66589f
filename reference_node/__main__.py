"""python -m reference_node."""

from reference_node.node import console

console()
