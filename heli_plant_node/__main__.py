"""python -m heli_plant_node."""

from heli_plant_node.node import console

console()
