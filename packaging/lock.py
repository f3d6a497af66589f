"""Turn `pip freeze` output into requirements.lock.

The ROS 2 wheels register each ROS package twice: as the PyPI distribution `ros-<name>` and as
an inner `<name>` (e.g. `rclpy==7.1.5` beside `ros-rclpy==7.1.6`) that PyPI does not serve.
Only the `ros-` distributions are kept.
"""

import sys


def main() -> None:
    """Filter stdin (pip freeze) to stdout."""
    lines = [ln.strip() for ln in sys.stdin if ln.strip() and not ln.startswith("#")]
    names = {ln.split("==")[0].lower().replace("_", "-") for ln in lines}
    for ln in lines:
        name = ln.split("==")[0].lower().replace("_", "-")
        if name == "pip" or (not name.startswith("ros-") and f"ros-{name}" in names):
            continue
        print(ln)


if __name__ == "__main__":
    main()
