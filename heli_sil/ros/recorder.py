"""The recorder node: the graph's topics into a rosbag2-layout MCAP bag.

Raw subscriptions hand over the exact CDR bytes, written unchanged at their stamps (topics and
bag: heli_sil.contract.recording). On SIGINT it spins until no message has come for
``drain_s`` (at most ``max_drain_s``: a publisher that never stops cannot keep it open), then
finishes the file: every state and command published before the stop is in the bag (SIGTERM:
at once).
"""

from __future__ import annotations

import signal
import sys
import time
from functools import partial
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from heli_sil.contract.graph import JOINT_STATES, RECORDER_QOS_DEPTH, REFERENCE, TOPIC_TYPES
from heli_sil.contract.recording import SETTINGS, Recording, StopRequest, SubscriptionPlan
from heli_sil.process import console_script, take_realtime_priority
from heli_sil.ros.common import (
    SampleCpu,
    declare_settings,
    graph_qos,
    make_executor,
    message_class,
    offered_qos,
)
from heli_sil.ros.run_link import RunLink, Tally, declare_run_link

EXIT_WRITE_ERROR = 4  # the bag could not be written (disk full): the run stops


class RecorderNode(Node):
    """Subscribes to ``topics`` and writes them to ``bag_dir``."""

    def __init__(self) -> None:
        super().__init__("recorder")
        p = declare_settings(self, SETTINGS)
        self.drain_s, self.max_drain_s = float(p["drain_s"]), float(p["max_drain_s"])
        session = declare_run_link(self)
        if not p["bag_dir"] and not session:
            raise ValueError("parameter bag_dir is required")
        self.plan = SubscriptionPlan(list(p["topics"]), list(p["min_publishers"]), session,
                                     float(p["publisher_wait_s"]))
        self._readers: dict[str, Any] = {}
        self.recording = Recording(float(p["flush_period_s"]), time.monotonic())
        if not session:
            self.recording.open(p["bag_dir"], p["run_info"])
        self.last_message_wall = time.monotonic()
        self.cpu = SampleCpu()  # per /joint_states sample: all of a sample's messages
        self.tally = Tally(subscribed=tuple(self.plan.topics))
        self._classes = {t: message_class(TOPIC_TYPES[t]) for t in self.plan.topics}
        for topic in self.plan.first:
            self._subscribe(topic)
        if session:  # a bag per run, on a conductor's orders (heli_sil.contract.run_protocol)
            RunLink(self, self.tally, lambda order: self.recording.open(
                order.bag_dir, order.run_info), close=lambda order: self.recording.close())
        self.get_logger().info(f"recording {len(self.plan.topics)} topics to "
                               f"{'a bag per run' if session else p['bag_dir']}")

    def _subscribe(self, topic: str) -> None:
        self._readers[topic] = self.create_subscription(
            self._classes[topic], topic, partial(self._on_message, topic),
            graph_qos(RECORDER_QOS_DEPTH), raw=True)

    def subscribe_the_rest(self, executor: Any) -> None:
        """The plan's next topics (the main loop's, between spins).

        The node leaves the executor while its subscriptions are made, and joins it again.
        """
        topics, note = self.plan.next(
            bool(self.tally.received[REFERENCE]),
            lambda: {t: s.get_publisher_count() for t, s in self._readers.items()},
            time.monotonic())
        if note is not None:
            self.get_logger().warn(note.text)
        if topics:
            executor.remove_node(self)
            for topic in topics:
                self._subscribe(topic)
            executor.add_node(self)

    def _on_message(self, topic: str, data: bytes) -> None:
        self.last_message_wall = time.monotonic()
        self.tally.received[topic] += 1
        if topic == JOINT_STATES:
            self.cpu.tick()
        for note in self.recording.write(topic, data, self.last_message_wall,
                                         lambda topic: offered_qos(self, topic)):
            if note.error:
                self.get_logger().error(note.text)
            else:
                self.get_logger().warn(note.text, throttle_duration_sec=5.0)


def main() -> int:
    """Console script ``heli_recorder``: records until SIGINT/SIGTERM, then drains and closes."""
    take_realtime_priority()  # a real-time run's recorder keeps up too (heli_sil.process)
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    signal.signal(signal.SIGINT, stop.on_signal)
    signal.signal(signal.SIGTERM, stop.on_signal)
    try:
        node = RecorderNode()
    except Exception as err:  # a bad parameter: report it and fail
        print(f"error: {err}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    executor.add_node(node)
    recording = node.recording
    try:
        while not stop.requested and recording.write_error is None:
            executor.spin_once(timeout_sec=0.1)
            node.subscribe_the_rest(executor)
            if (note := recording.flush_if_due(time.monotonic())) is not None:  # idle too
                node.get_logger().error(note.text)
        drain_end = time.monotonic() + node.max_drain_s
        # the quiet period counts from the stop at the earliest: a recorder that was behind
        # (nothing taken for drain_s) still takes what waits in its readers' queues
        node.last_message_wall = max(node.last_message_wall, time.monotonic())
        while (stop.drain and time.monotonic() < drain_end
               and time.monotonic() - node.last_message_wall < node.drain_s):
            executor.spin_once(timeout_sec=0.05)
    finally:
        if (note := recording.finish()) is not None:
            (node.get_logger().error if note.error else node.get_logger().info)(note.text)
        print(node.cpu.line(node.get_name()), flush=True)
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_WRITE_ERROR if recording.write_error is not None else 0


console = console_script(main)  # the console script heli_recorder (heli_sil.process)

if __name__ == "__main__":
    console()
