"""The transport's floor for ``heli-sil bench``: two rclpy processes that pass one message.

``python -m heli_sil.ros.ping_pong`` is the echo (every /bench/ping sent back on
/bench/pong); ``Pinger`` is the other side, with the graph's QoS, message type and executor,
so a round trip costs what one lockstep sample's exchange of messages costs, and nothing
of ours besides (heli_sil.tools.bench measures it).
"""

from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from heli_sil.contract.graph import MOTOR_NAMES
from heli_sil.ros.common import graph_qos, joint_state, run_node

PING, PONG = "/bench/ping", "/bench/pong"


def echo_main() -> int:
    """The echo side of the ping-pong: every /bench/ping is sent back on /bench/pong."""
    def factory() -> Node:
        node = rclpy.create_node("bench_echo")
        pub = node.create_publisher(JointState, PONG, graph_qos())
        node.create_subscription(JointState, PING, pub.publish, graph_qos())
        return node

    return run_node(factory)


class Pinger:
    """The ping side, in a context of its own on ``domain_id``; use as a context manager."""

    def __init__(self, domain_id: int) -> None:
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._node = rclpy.create_node("bench_ping", context=self._context)
        self._answered = False
        self._pub = self._node.create_publisher(JointState, PING, graph_qos())
        self._node.create_subscription(JointState, PONG, self._on_pong, graph_qos())
        self._executor = EventsExecutor(context=self._context)  # the graph's (make_executor)
        self._executor.add_node(self._node)
        self._msg = joint_state(0, MOTOR_NAMES, effort=np.zeros(2))

    def _on_pong(self, _msg: JointState) -> None:
        self._answered = True

    def wait_matched(self, timeout_s: float) -> None:
        """Until the echo reads our pings and publishes pongs (RuntimeError after the time)."""
        deadline = time.monotonic() + timeout_s
        while self._pub.get_subscription_count() < 1 or self._node.count_publishers(PONG) < 1:
            self._executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError(f"ping-pong echo not matched within {timeout_s:g} s")

    def warm_up(self, pings: int = 50) -> None:
        """Pings not waited for: the echo's publisher matches us meanwhile."""
        for _ in range(pings):
            self._answered = False
            self._pub.publish(self._msg)
            self._executor.spin_once(timeout_sec=1.0)

    def idle_until(self, monotonic_s: float) -> None:
        """Spin as a node does until ``monotonic_s`` (a paced ping-pong's period)."""
        while (left := monotonic_s - time.monotonic()) > 0:
            self._executor.spin_once(timeout_sec=left)

    def round_trip(self) -> float:
        """One ping and its pong: the seconds between them."""
        self._answered = False
        t0 = time.perf_counter()
        self._pub.publish(self._msg)
        while not self._answered:
            self._executor.spin_once(timeout_sec=1.0)
        return time.perf_counter() - t0

    def __enter__(self) -> Pinger:
        return self

    def __exit__(self, *exc: object) -> None:
        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)


if __name__ == "__main__":
    sys.exit(echo_main())
