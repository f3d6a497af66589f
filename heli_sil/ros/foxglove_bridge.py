"""Live view: the graph's topics streamed to Foxglove through foxglove-sdk's WebSocket server.

A node with raw subscriptions (the recorder's way) hands the exact CDR bytes to one Foxglove
channel per topic, with the ``ros2msg`` schema rosbag2 would store, so Foxglove decodes them
as it decodes a ROS 2 bag. The server listens on localhost only (``port``, default 8765):
open Foxglove, "Open connection", ``ws://localhost:8765``; docs/foxglove_layout.json opens
the plots of the README's "Live view in Foxglove".

One channel is derived, not a ROS topic: ``/reference/at_joint_states`` holds, for each
/joint_states sample, the reference of the same stamp (a sensor_msgs/JointState, pitch and yaw
in ``position``), paired from the /reference horizons (heli_sil.contract.reference_at_states),
so a Plot panel draws theta_r beside theta at every sample. The bridge is off the graph's hot
path: nothing waits for it.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import foxglove
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy

from heli_sil.contract.cdr import (
    CdrError,
    JointStateEncoder,
    decode_joint_trajectory,
    leading_stamp_ns,
)
from heli_sil.contract.graph import (
    JOINT_STATES,
    REFERENCE,
    REFERENCE_HISTORY_DEPTH,
    REFERENCE_JOINTS,
    STAMPED_TOPICS,
    TOPIC_TYPES,
    require_known_topics,
)
from heli_sil.contract.reference_at_states import ReferenceAtStates, Sample
from heli_sil.contract.rosbag import message_definition
from heli_sil.process import console_script
from heli_sil.ros.common import graph_qos, message_class, run_node

REFERENCE_AT_STATES = "/reference/at_joint_states"  # the derived channel


def ros2msg_schema(type_name: str) -> foxglove.Schema:
    """The schema rosbag2 stores for ``type_name``, as a Foxglove channel's."""
    return foxglove.Schema(name=type_name, encoding="ros2msg",
                           data=message_definition(type_name).encode("utf-8"))


class FoxgloveBridge(Node):
    """Subscribes to ``topics`` and logs every message to its Foxglove channel."""

    def __init__(self) -> None:
        super().__init__("foxglove_bridge")
        port = int(self.declare_parameter("port", 8765, ParameterDescriptor(
            description="WebSocket port on 127.0.0.1", read_only=True)).value)
        topics = list(self.declare_parameter("topics", STAMPED_TOPICS,
                                              ParameterDescriptor(
            description="topics to stream", read_only=True)).value)
        require_known_topics(topics)
        self.server = foxglove.start_server(name="heli-sil", host="127.0.0.1", port=port)
        self._channels: dict[str, Any] = {}
        for topic in topics:
            self._channels[topic] = foxglove.Channel(
                topic, schema=ros2msg_schema(TOPIC_TYPES[topic]), message_encoding="cdr")
            qos = (graph_qos(REFERENCE_HISTORY_DEPTH, DurabilityPolicy.TRANSIENT_LOCAL)
                   if topic == REFERENCE else graph_qos(100))  # the horizons already sent
            self.create_subscription(message_class(TOPIC_TYPES[topic]), topic,
                                     partial(self._forward, topic),
                                     qos, raw=True)
        self._pairing: ReferenceAtStates | None = None
        if JOINT_STATES in topics and REFERENCE in topics:
            self._pairing = ReferenceAtStates()
            self._encode = JointStateEncoder(REFERENCE_JOINTS, "position").encode
            self._channels[REFERENCE_AT_STATES] = foxglove.Channel(
                REFERENCE_AT_STATES, schema=ros2msg_schema(TOPIC_TYPES[JOINT_STATES]),
                message_encoding="cdr")
        self.get_logger().info(f"Foxglove live view on ws://127.0.0.1:{self.server.port} "
                               f"({len(topics)} topics"
                               + (f", {REFERENCE_AT_STATES}" if self._pairing else "") + ")")

    def _forward(self, topic: str, data: bytes) -> None:
        stamp = leading_stamp_ns(data)
        self._channels[topic].log(bytes(data), log_time=stamp)
        if self._pairing is None:
            return
        if topic == JOINT_STATES:
            self._log_references(self._pairing.state(stamp))
        elif topic == REFERENCE:
            try:
                self._log_references(self._pairing.reference(decode_joint_trajectory(data)))
            except CdrError:
                pass  # the controllers say so; the live view shows the rest

    def _log_references(self, samples: list[Sample]) -> None:
        channel = self._channels[REFERENCE_AT_STATES]
        for stamp, positions in samples:
            channel.log(self._encode(stamp, positions), log_time=stamp)

    def destroy_node(self) -> None:
        """Stop the server with the node."""
        self.server.stop()
        super().destroy_node()


def main() -> int:
    """Console script ``heli_foxglove_bridge``."""
    return run_node(FoxgloveBridge)


console = console_script(main)  # the console script heli_foxglove_bridge (heli_sil.process)

if __name__ == "__main__":
    console()
