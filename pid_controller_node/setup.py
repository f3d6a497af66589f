"""ament_python package of this node directory (colcon build); see packaging/ament_setup.py."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "packaging"))
from ament_setup import setup_node_package  # noqa: E402

setup_node_package(__file__)
