"""heli-sil command line, orchestration and ROS 2 glue around heli_core."""

__version__ = "0.1.0"
