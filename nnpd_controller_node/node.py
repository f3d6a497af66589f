"""Entry point of the NNPD controller node; the wiring is heli_sil.controller_node."""

from heli_sil.controller_node import ControllerNode
from heli_sil.ros_common import run_node


def main() -> int:
    """Console script ``nnpd_controller_node``."""
    return run_node(lambda: ControllerNode("nnpd"))
