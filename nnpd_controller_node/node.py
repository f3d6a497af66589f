"""Entry point of the NNPD controller node; the wiring is heli_sil.ros.controller_node."""

from heli_sil.ros.common import run_node
from heli_sil.ros.controller_node import ControllerNode


def main() -> int:
    """Console script ``nnpd_controller_node``."""
    return run_node(lambda: ControllerNode("nnpd"))
