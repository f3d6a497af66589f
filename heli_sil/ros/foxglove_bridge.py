"""Live view: the graph's topics streamed to Foxglove through foxglove-sdk's WebSocket server.

A node with raw subscriptions (the recorder's way) hands the exact CDR bytes to one Foxglove
channel per topic, with the ``ros2msg`` schema rosbag2 would store, so Foxglove decodes them
as it decodes a ROS 2 bag. The server listens on localhost only (``port``, default 8765):
open Foxglove, "Open connection", ``ws://localhost:8765``.
"""

from __future__ import annotations

from typing import Any

import foxglove
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from heli_sil.contract.cdr import leading_stamp_ns
from heli_sil.contract.graph import TOPIC_TYPES
from heli_sil.evaluation.bag import message_definition
from heli_sil.process import console_script
from heli_sil.ros.common import graph_qos, run_node
from heli_sil.ros.recorder import message_class


class FoxgloveBridge(Node):
    """Subscribes to ``topics`` and logs every message to its Foxglove channel."""

    def __init__(self) -> None:
        super().__init__("foxglove_bridge")
        port = int(self.declare_parameter("port", 8765, ParameterDescriptor(
            description="WebSocket port on 127.0.0.1", read_only=True)).value)
        topics = list(self.declare_parameter("topics", sorted(TOPIC_TYPES), ParameterDescriptor(
            description="topics to stream", read_only=True)).value)
        unknown = [t for t in topics if t not in TOPIC_TYPES]
        if unknown:
            raise ValueError(f"no known type for topic(s) {unknown}")
        self.server = foxglove.start_server(name="heli-sil", host="127.0.0.1", port=port)
        self._channels: dict[str, Any] = {}
        for topic in topics:
            type_name = TOPIC_TYPES[topic]
            schema = foxglove.Schema(name=type_name, encoding="ros2msg",
                                     data=message_definition(type_name).encode("utf-8"))
            self._channels[topic] = foxglove.Channel(topic, schema=schema,
                                                     message_encoding="cdr")
            self.create_subscription(message_class(type_name), topic,
                                     lambda data, topic=topic: self._forward(topic, data),
                                     graph_qos(100), raw=True)
        self.get_logger().info(f"Foxglove live view on ws://127.0.0.1:{self.server.port} "
                               f"({len(topics)} topics)")

    def _forward(self, topic: str, data: bytes) -> None:
        self._channels[topic].log(bytes(data), log_time=leading_stamp_ns(data))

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
