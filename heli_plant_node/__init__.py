"""heli_plant_node: the simulated helicopter at 100 Hz, a thin shell over heli_core.plant.

Holds the node (``node``: scheduling and I/O of one run) and its runs in a graph that stays up
(``runs``, through the node's ``RunHost`` boundary).

May import: every layer of heli_sil and heli_core; not the other node packages.
"""
