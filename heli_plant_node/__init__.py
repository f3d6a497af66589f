"""heli_plant_node: the simulated helicopter at 100 Hz (thin shell over heli_core.plant)."""
