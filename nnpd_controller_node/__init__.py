"""nnpd_controller_node: the NNPD (heli_core.nnpd, heli_core.neural_net) as a ROS 2 node.

Holds its console script (``node``): the controller shell shared with the PID
(heli_sil.ros.controller_node; why it is shared is in docs/architecture.md, "Node shells") with
the NNPD law. May import: every layer of heli_sil and heli_core; not the other node packages.
"""
