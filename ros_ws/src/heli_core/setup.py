"""ament_python package heli_core (colcon build); the code is ./heli_core, a link to the repo's."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "packaging"))
from ament_setup import setup_library_package  # noqa: E402

setup_library_package(__file__, ['data/params/*.yaml', 'data/scenarios/*.yaml', 'data/scenarios/*.md'])
