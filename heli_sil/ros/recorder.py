"""The recorder node: the graph's topics into a rosbag2-layout MCAP bag (heli_sil.contract.rosbag).

Raw subscriptions hand over the exact CDR bytes, which are written unchanged. ``log_time`` is
the message's own stamp (header stamp, or the clock value on /clock): simulated time, and the
same for the same seed, so a bag is reproducible; rosbag2 would write the receive time.
On SIGINT it keeps spinning until no message has arrived for ``drain_s`` (at most
``max_drain_s``, so a publisher that never stops cannot keep it open), then finishes the file,
so every state and command published before the stop is in the bag. On SIGTERM it finishes
the file at once.
"""

from __future__ import annotations

import importlib
import json
import signal
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from heli_core.config import ConfigError
from heli_sil.contract.cdr import leading_stamp_ns
from heli_sil.contract.graph import (
    JOINT_STATES,
    RECORDER_QOS_DEPTH,
    REFERENCE,
    RUN_SUMMARY,
    TOPIC_TYPES,
)
from heli_sil.contract.rosbag import BagWriter, qos_profile_dict
from heli_sil.contract.run_protocol import RunOrder
from heli_sil.process import console_script
from heli_sil.ros.common import SampleCpu, graph_qos, make_executor
from heli_sil.ros.run_link import RunLink, Tally, declare_run_link

EXIT_WRITE_ERROR = 4  # the bag could not be written (disk full): the run stops


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type``."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RecorderNode(Node):
    """Subscribes to ``topics`` and writes them to ``bag_dir``."""

    def __init__(self) -> None:
        super().__init__("recorder")
        bag_dir = self.declare_parameter("bag_dir", "", ParameterDescriptor(
            description="bag directory to create (must not exist)", read_only=True)).value
        topics = self.declare_parameter("topics", sorted(set(TOPIC_TYPES) - {RUN_SUMMARY}),
                                         ParameterDescriptor(
            description="topics to record (types from the graph contract; the run summary "
                        "has no stamp: not by default)",
            read_only=True)).value
        run_info = self.declare_parameter("run_info", "{}", ParameterDescriptor(
            description="JSON stored in the bag: seed, scenario, parameters, version",
            read_only=True)).value
        self.drain_s = float(self.declare_parameter("drain_s", 0.5, ParameterDescriptor(
            description="after SIGINT, stop when no message came for this long [unit: s]",
            read_only=True)).value)
        self.max_drain_s = float(self.declare_parameter("max_drain_s", 3.0, ParameterDescriptor(
            description="bound on the drain after SIGINT [unit: s]", read_only=True)).value)
        self.flush_period_s = float(self.declare_parameter("flush_period_s", 0.2,
                                                           ParameterDescriptor(
            description="write the open chunk to the file this often, so that a killed "
                        "recorder loses at most this much wall time [unit: s]",
            read_only=True)).value)
        min_publishers = list(self.declare_parameter(
            "min_publishers", [0], ParameterDescriptor(
                description="per topic of `topics`: how many publishers each must have "
                            "matched before /joint_states is read (the orchestrator sets "
                            "the run's writers); [0]: none", read_only=True)).value)
        self.publisher_wait_s = float(self.declare_parameter(
            "publisher_wait_s", 20.0, ParameterDescriptor(
                description="bound on that wait; then it records what it has, with a "
                            "warning [unit: s]", read_only=True)).value)
        self._flushed_at = time.monotonic()
        session = declare_run_link(self)
        if not bag_dir and not session:
            raise ValueError("parameter bag_dir is required")
        unknown = [t for t in topics if t not in TOPIC_TYPES]
        if unknown:
            raise ValueError(f"no known type for topic(s) {unknown}")
        if min_publishers != [0] and len(min_publishers) != len(topics):
            raise ValueError(f"min_publishers has {len(min_publishers)} entries for "
                             f"{len(topics)} topics")
        self._min_publishers = (dict(zip(topics, min_publishers, strict=True))
                                if min_publishers != [0] else {})
        self._readers: dict[str, Any] = {}
        self.writer: BagWriter | None = None  # in a session: between runs, none
        self._added: set[str] = set()
        if not session:
            self._open(bag_dir, run_info)
        self.last_message_wall = time.monotonic()
        self.cpu = SampleCpu()  # per /joint_states sample: all of a sample's messages
        self.tally = Tally(subscribed=tuple(topics))
        self.outside_runs = 0  # a session's messages that came while no bag was open
        self.write_error: str | None = None  # set when the bag cannot be written (disk full)
        self.last_stamp_ns = 0  # of the last message written
        self.malformed = 0  # messages whose bytes hold no stamp (recorded all the same)
        self._classes = {t: message_class(TOPIC_TYPES[t]) for t in topics}
        # A run: the reference goes out once, ahead, to whoever is matched then; the plant's
        # gate does not see that match (an external controller need not read /reference).
        # So the recorder reads the reference first and subscribes to the rest, /joint_states
        # among them, only once it has it: the plant, waiting for the recorder's /joint_states
        # reader, cannot start a run whose reference the bag would lack. /joint_states comes
        # last, once every other topic has matched the writers the run has (min_publishers):
        # endpoint discovery between two nodes was seen to take 2.3 s more now and then, and
        # a run that started meanwhile lost the commands of the controller not yet heard (and
        # in a swap the incoming one waited for the recorder: samples went at 0 V). A session
        # has the protocol's readiness instead.
        self._later = [t for t in topics if t != REFERENCE] if (
            not session and REFERENCE in topics) else []
        self._waiting_since: float | None = None
        for topic in [REFERENCE] if self._later else topics:
            self._subscribe(topic)
        if session:  # a bag per run, on a conductor's orders (heli_sil.contract.run_protocol)
            RunLink(self, self.tally, lambda order: self._open(order.bag_dir, order.run_info),
                        close=self._close)
        self.get_logger().info(f"recording {len(topics)} topics to "
                               f"{'a bag per run' if session else bag_dir}")

    def _open(self, bag_dir: str, run_info: str) -> None:
        """Start a bag (a session's run: the one before is finished first)."""
        try:
            json.loads(run_info)  # reject invalid JSON at start-up
        except json.JSONDecodeError as err:
            raise ConfigError(f"run_info is not JSON: {err}") from None
        if self.writer is not None:
            self.writer.close()
        if not bag_dir or Path(bag_dir).exists():
            raise ConfigError(f"the bag directory must be given and must not exist: "
                              f"{bag_dir!r}")
        self.writer = BagWriter(Path(bag_dir), custom_data={"heli_sil_run_info": run_info})
        self._added = set()

    def _close(self, order: RunOrder) -> str:
        """A session's close: finish the run's bag; what it holds."""
        if self.writer is None:
            return "no bag open"
        self.writer.close()
        counts = self.writer.message_counts()
        self.writer = None
        return f"bag closed: {sum(counts.values())} messages {counts}"

    def flush_if_due(self) -> None:
        """Flush the bag every ``flush_period_s`` (mcap chunks are kept in memory until)."""
        now = time.monotonic()
        if self.writer is not None and now - self._flushed_at >= self.flush_period_s:
            self._flushed_at = now
            self.writer.flush()

    def _offered_qos(self, topic: str) -> list[dict[str, Any]]:
        profiles = []
        for info in self.get_publishers_info_by_topic(topic):
            q = info.qos_profile
            profiles.append(qos_profile_dict(
                reliable=q.reliability == ReliabilityPolicy.RELIABLE,
                transient_local=q.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                depth=int(q.depth)))
        return profiles or [qos_profile_dict()]

    def _subscribe(self, topic: str) -> None:
        self._readers[topic] = self.create_subscription(
            self._classes[topic], topic, lambda data, topic=topic: self._on_message(topic, data),
            graph_qos(RECORDER_QOS_DEPTH), raw=True)

    def subscribe_the_rest(self, executor: Any) -> None:
        """Once the reference is in, the other topics; /joint_states once they hear all.

        From the main loop, between spins (see __init__); the node leaves the executor while
        its subscriptions are made and joins it again with all of them.
        """
        if not self._later or not self.tally.received[REFERENCE]:
            return
        now = time.monotonic()
        if self._waiting_since is None:
            topics = [t for t in self._later if t != JOINT_STATES]
            self._later = [t for t in self._later if t == JOINT_STATES]
            self._waiting_since = now
        elif self._writers_heard(now):
            topics, self._later = self._later, []
        else:
            return
        executor.remove_node(self)
        for topic in topics:
            self._subscribe(topic)
        executor.add_node(self)

    def _writers_heard(self, now: float) -> bool:
        """Every subscription has the publishers the run has (or the wait is over)."""
        assert self._waiting_since is not None
        short = {t: (s.get_publisher_count(), self._min_publishers.get(t, 0))
                 for t, s in self._readers.items()
                 if s.get_publisher_count() < self._min_publishers.get(t, 0)}
        if not short:
            return True
        if now - self._waiting_since > self.publisher_wait_s:
            self.get_logger().warn(f"after {self.publisher_wait_s} s these topics have not "
                                   f"matched all their publishers (have, want): {short}; "
                                   "recording what comes")
            return True
        return False

    def _on_message(self, topic: str, data: bytes) -> None:
        self.last_message_wall = time.monotonic()
        self.tally.received[topic] += 1
        if topic == JOINT_STATES:
            self.cpu.tick()
        if self.writer is None:  # cannot happen in a session that follows the protocol
            self.outside_runs += 1
            self.get_logger().warn(f"{self.outside_runs} messages came while no run's bag was "
                                   "open; not recorded", throttle_duration_sec=5.0)
            return
        if self.write_error is not None:
            return  # recording stopped: the graph is being stopped
        try:
            t = leading_stamp_ns(data)
        except ValueError:  # not the message it should be: kept (nothing lost), at the last time
            t = self.last_stamp_ns
            self.malformed += 1
            self.get_logger().warn(f"{self.malformed} message(s) on {topic} hold no stamp; "
                                   "recorded at the last stamp", throttle_duration_sec=5.0)
        try:
            if topic not in self._added:
                self.writer.add_topic(topic, TOPIC_TYPES[topic], self._offered_qos(topic))
                self._added.add(topic)
            self.writer.write(topic, bytes(data), t)
            self.flush_if_due()
            self.last_stamp_ns = t
        except OSError as err:  # the disk is full (or gone): one clear error, then stop
            self.fail(err)

    def fail(self, err: OSError) -> None:
        """The bag cannot be written: say it once; the main loop then stops the recorder."""
        self.write_error = (f"cannot write the bag ({err.strerror or err}) after t = "
                            f"{self.last_stamp_ns * 1e-9:.2f} s; recording stopped, the "
                            "records before stay readable (analyze)")
        self.get_logger().error(self.write_error)


def main() -> int:
    """Console script ``heli_recorder``: records until SIGINT/SIGTERM, then drains and closes."""
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = {"requested": False, "drain": True}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop["requested"] = True
        if signum == signal.SIGTERM:
            stop["drain"] = False

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = RecorderNode()
    except Exception as err:  # a bad parameter: report it and fail
        print(f"error: {err}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    executor.add_node(node)
    try:
        while not stop["requested"] and node.write_error is None:
            executor.spin_once(timeout_sec=0.1)
            node.subscribe_the_rest(executor)
            try:
                node.flush_if_due()  # idle too: what came last is on disk soon
            except OSError as err:
                node.fail(err)
        drain_end = time.monotonic() + node.max_drain_s
        # the quiet period counts from the stop at the earliest: a recorder that was behind
        # (nothing taken for drain_s) still takes what waits in its readers' queues
        node.last_message_wall = max(node.last_message_wall, time.monotonic())
        while (stop["drain"] and time.monotonic() < drain_end
               and time.monotonic() - node.last_message_wall < node.drain_s):
            executor.spin_once(timeout_sec=0.05)
    finally:
        if node.writer is not None:
            try:
                node.writer.close()
                counts = node.writer.message_counts()
                node.get_logger().info(f"bag closed: {sum(counts.values())} messages {counts}")
            except OSError as err:  # no room for the summary: the records before it stay
                if node.write_error is None:  # else said already
                    node.get_logger().error(f"could not finish the bag ({err.strerror or err})"
                                            "; its complete records are readable (analyze)")
        print(node.cpu.line(node.get_name()), flush=True)
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return EXIT_WRITE_ERROR if node.write_error is not None else 0


console = console_script(main)  # the console script heli_recorder (heli_sil.process)

if __name__ == "__main__":
    console()
