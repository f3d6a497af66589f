"""reference_node: publishes the circular reference for each sample (thin shell over heli_core)."""
