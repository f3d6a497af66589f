"""reference_node: publishes the circular reference for each sample (a thin shell over heli_core).

Holds the node (``node``). May import: every layer of heli_sil and heli_core; not the other
node packages.
"""
