"""The core imports no rclpy: it must run and be tested without ROS."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_core_sources_do_not_mention_rclpy():
    for path in (ROOT / "heli_core").rglob("*.py"):
        text = path.read_text()
        assert "import rclpy" not in text and "from rclpy" not in text, path

# importing every module of the pure layers loads no rclpy: tests/test_architecture.py
