"""Offline evaluation (no rclpy): what reads bags and rows and writes tables and figures.

Holds the streaming bag reader and MAE (``analysis``), a study's bookkeeping and the engines'
interface (``study``: no engine here), the Monte Carlo's settings, rows, resume and table
(``montecarlo``), the in-process runs as an engine (``inprocess``: the core's batch
simulation, no graph), paired statistics (``paired``), the report (``report``,
``sensitivity``), the calibration study (``calibrate``, ``calibrate_space``,
``calibrate_report``) and a rig's identification from its bags (``identification``,
``identify_data``, ``identify_report``).

May import: heli_core and heli_sil.contract. Never an engine that starts graphs (those are
tools, passed in as ``study.Engine``).
"""
