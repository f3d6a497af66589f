"""The conductor of a graph that stays up: the rclpy node that sends orders and hears reports.

heli_sil.tools.persistent_graph decides what to send and when (the run's state machine); this
is its ROS side: one node ``heli_sil_conductor`` in a context of its own on the graph's
domain, publishing orders on RUN_TOPIC and taking the nodes' reports on STATUS_TOPIC
(heli_sil.contract.run_protocol), spun by its own events executor, one callback at a time,
from the thread that waits.
"""

from __future__ import annotations

from collections.abc import Callable

import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import String

from heli_sil.contract.run_protocol import RUN_TOPIC, STATUS_TOPIC, RunOrder
from heli_sil.ros.common import graph_qos
from heli_sil.ros.run_link import RUN_QOS_DEPTH


class Conductor:
    """Orders out, reports in (``on_report`` gets each report's JSON text)."""

    def __init__(self, domain_id: int, on_report: Callable[[str], None]) -> None:
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._node = rclpy.create_node("heli_sil_conductor", context=self._context)
        qos = graph_qos(RUN_QOS_DEPTH)
        self._pub = self._node.create_publisher(String, RUN_TOPIC, qos)
        self._on_report = on_report
        self._sub = self._node.create_subscription(String, STATUS_TOPIC, self._report, qos)
        self._executor = EventsExecutor(context=self._context)
        self._executor.add_node(self._node)

    def _report(self, msg: String) -> None:
        self._on_report(msg.data)

    def send(self, order: RunOrder) -> None:
        """Publish ``order``."""
        self._pub.publish(String(data=order.to_json()))

    def spin_once(self, timeout_s: float) -> None:
        """Deliver what has arrived (a report), waiting up to ``timeout_s``."""
        self._executor.spin_once(timeout_sec=timeout_s)

    def connected(self, nodes: int) -> bool:
        """Whether ``nodes`` nodes read the orders and send reports (both matched)."""
        return (self._pub.get_subscription_count() >= nodes
                and self._sub.get_publisher_count() >= nodes)

    def writers(self, topic: str) -> int:
        """Publishers of ``topic`` on the domain (any node's)."""
        return int(self._node.count_publishers(topic))

    def readers(self, topic: str) -> int:
        """Subscriptions of ``topic`` on the domain (any node's)."""
        return int(self._node.count_subscribers(topic))

    def close(self) -> None:
        """Leave the domain."""
        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)
