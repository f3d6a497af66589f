"""The plant node's endpoints: its topics, their QoS and encoding, what it waits to match.

Each state goes out as raw CDR (heli_sil.contract.cdr) on /joint_states, then its stamp on
/clock; the status on /diagnostics; a run's RunSummary as JSON on the latched
/heli_plant/run_summary. /voltages comes in raw, to ``on_command``. Every publication is
counted in the run's tally. What this needs of the node is a place for the endpoints: it
never reads the node's fields.
"""

from __future__ import annotations

from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from heli_sil.contract import cdr
from heli_sil.contract import graph as g
from heli_sil.contract.plant_settings import PlantSettings
from heli_sil.contract.run_protocol import Tally
from heli_sil.contract.run_summary import RunSummary
from heli_sil.ros import common as ros


class PlantEndpoints:
    """The plant's publishers and its /voltages subscription."""

    def __init__(self, node: Node, tally: Tally, settings: PlantSettings,
                 on_command: Callable[[bytes], None]) -> None:
        self._node, self._tally, qos = node, tally, ros.graph_qos()
        self._diagnostics = node.create_publisher(DiagnosticArray, g.DIAGNOSTICS, qos)
        self._clock = node.create_publisher(Clock, g.CLOCK, qos)
        self._states = node.create_publisher(JointState, g.JOINT_STATES, qos)
        self._state_cdr = cdr.JointStateEncoder(g.JOINT_NAMES, "position")
        self._summary = node.create_publisher(String, g.RUN_SUMMARY, ros.graph_qos(
            g.LATCHED[g.RUN_SUMMARY], DurabilityPolicy.TRANSIENT_LOCAL))
        commands = node.create_subscription(JointState, g.VOLTAGES, on_command, qos,
                                            raw=True)  # CDR in and out: contract.cdr
        # what the first run waits for (ros.wait_for_matches)
        self.matches = {g.JOINT_STATES: (self._states, ros.declare_min_subscribers(node)),
                        g.CLOCK: (self._clock, settings.min_clock_subscribers),
                        g.VOLTAGES: (commands, settings.min_command_publishers)}

    def state(self, stamp_ns: int, angles_rad: list[float]) -> None:
        """The state first (it is what the loop waits on), then the clock."""
        self._states.publish(self._state_cdr.encode(stamp_ns, angles_rad))
        self._clock.publish(cdr.encode_clock(stamp_ns))
        self._tally.published.update((g.JOINT_STATES, g.CLOCK))

    def status(self, stamp_ns: int, level: int, message: str, values: dict[str, object]
               ) -> None:
        """The plant's /diagnostics status (0 OK, 1 WARN, 2 ERROR)."""
        self._tally.published[g.DIAGNOSTICS] += 1
        ros.publish_unless_shut_down(self._node, self._diagnostics, ros.diagnostic_status(
            stamp_ns, f"{g.PLANT.name}: plant", level, message, values))

    def summary(self, summary: RunSummary) -> None:
        """The run's summary, latched for a late reader."""
        ros.publish_unless_shut_down(self._node, self._summary, String(data=summary.to_json()))
