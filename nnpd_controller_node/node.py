"""Entry point of the NNPD controller node; the wiring is heli_sil.ros.controller_node."""

from heli_sil.process import console_script
from heli_sil.ros.controller_node import run_controller


def main() -> int:
    """Console script ``nnpd_controller_node``."""
    return run_controller("nnpd")


console = console_script(main)  # the console script nnpd_controller_node (heli_sil.process)
