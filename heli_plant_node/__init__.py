"""heli_plant_node: the simulated helicopter at 100 Hz, a thin shell over heli_core.plant.

Holds the node (``node``: the shell, scheduling and I/O of one run), its topics (``endpoints``),
the executor's waits for what heli_sil.contract.plant_schedule decides (``schedule``), the
command writers' lifecycles (``writers``) and its runs in a graph that stays up (``runs``,
through the node's ``RunHost`` boundary). None of them reads the node's fields.

May import: every layer of heli_sil and heli_core; not the other node packages.
"""
