"""What a user runs: the command line, starting and watching graphs, the benchmarks.

Holds the CLI (``cli``), the orchestrator (one graph run: ``orchestrator``), process
supervision (``supervise``) and the fork server (``forkserver``, ``forkserver_loop``), ROS
domain leases (``leases``), the graph that stays up (``persistent_graph``) and its retrying
runner (``graph_runner``), the Monte Carlo's engines (``engines``: in-process, local graphs,
Dask ``cluster``), other hosts and network namespaces (``hosts``), the benchmarks (``bench``,
``bench_study``) and the /proc CPU and RSS accounting (``accounting``).

May import: every layer below (heli_core, heli_sil.contract, heli_sil.evaluation,
heli_sil.ros). Not the node packages.
"""
