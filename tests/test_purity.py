"""The core imports no rclpy: it must run and be tested without ROS."""

import pkgutil
import subprocess
import sys
from pathlib import Path

import heli_core

ROOT = Path(__file__).resolve().parents[1]


def test_core_sources_do_not_mention_rclpy():
    for path in (ROOT / "heli_core").rglob("*.py"):
        text = path.read_text()
        assert "import rclpy" not in text and "from rclpy" not in text, path


def test_importing_the_whole_core_loads_no_rclpy():
    modules = [m.name for m in pkgutil.iter_modules(heli_core.__path__, "heli_core.")]
    code = ("import importlib, sys\n"
            f"for m in {modules!r}: importlib.import_module(m)\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')]\n"
            "print(bad); sys.exit(1 if bad else 0)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
