"""ROS glue: rclpy lives here and in the node packages, nowhere else.

Holds what every node shares (``common``: QoS, stamps, ``run_node``; ``dds``: the graph's DDS
environment; ``scenario_parameters``: scenario <-> ROS parameters), the nodes' link to a graph
that stays up (``run_link``) and its conductor (``conductor``), the transport's floor for the
benchmarks (``ping_pong``), the ros2cli-like command-line node (``introspect``, with
``discovery``) and the swap.

It also holds the node shells that are no one node package's: the controller shell
(``controller_node``, with ``controller_parameters`` and ``controller_endpoints``), which both
controller packages share, and the recorder and the Foxglove bridge, the graph's own
instruments. Why they live here is written once, in docs/architecture.md ("Node shells").

May import: heli_core, heli_sil.contract, heli_sil.evaluation.
"""
