"""What the orchestrator knows of a running plant's status, as data.

``heli-sil run`` (heli_sil.tools.orchestrator) learns that the run is over from the plant's
RunSummary file (heli_sil.contract.run_summary), or from its exit. Two more things it learns
from the plant's ``/diagnostics``, never from its log, through this watch:

- the commands stopped coming (0 V after the command timeout) and came back: the key
  ``command_timeout``;
- the body rests on its table with the motors off, and that state has been published: the
  key ``resting``.

The plant sends its status at once when either key changes (and at 1 Hz besides), so the
watch follows them as closely as its log did.
"""

from __future__ import annotations

import os
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor

from heli_sil.contract.graph import DIAGNOSTICS, PLANT
from heli_sil.ros.common import graph_qos
from heli_sil.ros.dds import participant_environment

PLANT_STATUS = f"{PLANT.name}: plant"  # the plant's DiagnosticStatus name
class PlantWatch:
    """An rclpy node of its own on the graph's domain that follows the plant (see above).

    ``timed_out`` and ``timed_out_at_s`` (simulated time of the first status saying so);
    ``resting``; ``states`` (the states the plant had published by its last status).
    """

    def __init__(self, domain_id: int, env: dict[str, str]) -> None:
        self.timed_out, self.resting = False, False
        self.timed_out_at_s: float | None = None
        self.states: int | None = None  # the plant's states published, by its last status
        self._context = rclpy.Context()
        with participant_environment(env):
            rclpy.init(context=self._context, domain_id=domain_id)
            self._node = rclpy.create_node(f"heli_sil_run_{os.getpid()}",
                                           context=self._context,
                                           start_parameter_services=False)
            self._node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_status,
                                           graph_qos())
        self._executor = EventsExecutor(context=self._context)
        self._executor.add_node(self._node)

    def _on_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name != PLANT_STATUS:
                continue
            values = {kv.key: kv.value for kv in status.values}
            timed_out = values.get("command_timeout") == "true"
            if (states := values.get("states", "")).isdigit():
                self.states = int(states)
            if timed_out and not self.timed_out:
                self.timed_out_at_s = _seconds(values.get("simulated_time_s"))
            self.timed_out = timed_out
            self.resting = values.get("resting") == "true"

    def spin(self, seconds: float) -> None:
        """Take in what came, for up to ``seconds``."""
        end = time.monotonic() + seconds
        while True:
            self._executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))
            if time.monotonic() >= end:
                return

    def close(self) -> None:
        """Leave the domain."""
        self._executor.remove_node(self._node)
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)


def _seconds(text: str | None) -> float | None:
    try:
        return float(text) if text is not None else None
    except ValueError:
        return None
