"""rclpy helpers shared by the node shells: QoS, stamps, message conversion, main()."""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from numpy.typing import NDArray
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from heli_core.config import ConfigError
from heli_core.errors import HeliSilError
from heli_sil.contract.graph import QOS_DEPTH, split_ns
from heli_sil.contract.graph import stamp_ns as stamp_ns  # re-exported for the node shells
from heli_sil.process import take_realtime_priority

Array = NDArray[np.float64]


def graph_qos(depth: int = QOS_DEPTH,
              durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    """Reliable, keep-last: the QoS of every topic (heli_sil.contract.graph).

    Volatile, but for /reference, whose publisher is transient local (volatile readers match).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type``."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def offered_qos(node: Node, topic: str) -> list[dict[str, Any]]:
    """The QoS of ``topic``'s publishers as a bag stores them (rosbag2's default if none)."""
    from heli_sil.contract.rosbag import qos_profile_dict  # defers mcap (the recorder's alone)
    profiles = []
    for info in node.get_publishers_info_by_topic(topic):
        q = info.qos_profile
        profiles.append(qos_profile_dict(
            reliable=q.reliability == ReliabilityPolicy.RELIABLE,
            transient_local=q.durability == DurabilityPolicy.TRANSIENT_LOCAL,
            depth=int(q.depth)))
    return profiles or [qos_profile_dict()]


def to_time(ns: int) -> Time:
    """builtin_interfaces/Time of a stamp in ns."""
    sec, nsec = split_ns(ns)
    return Time(sec=sec, nanosec=nsec)



def joint_state(stamp: int, names: Sequence[str], position: Array | None = None,
                effort: Array | None = None, frame_id: str = "") -> JointState:
    """A JointState with the given stamp (ns), names and values."""
    msg = JointState()
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    if position is not None:
        msg.position = [float(v) for v in position]
    if effort is not None:
        msg.effort = [float(v) for v in effort]
    return msg


class MatchedPublisher:
    """A publisher that holds messages until ``min_subscribers`` subscriptions are matched.

    With volatile QoS a message published before a subscriber is matched is lost to it; the
    graph's first samples must reach every node (and the recorder), so they wait here.
    Messages are kept in order and flushed as soon as the match count is reached.
    """

    def __init__(self, node: Node, publisher: Any, min_subscribers: int) -> None:
        self.publisher = publisher
        self.min_subscribers = min_subscribers
        self._node = node
        self._held: list[object] = []
        self._open = min_subscribers <= 0
        self._timer = None if self._open else node.create_timer(0.01, self.flush)

    def publish(self, msg: object) -> None:
        """Publish now if matched, else hold."""
        if self._open or self.flush():
            self.publisher.publish(msg)
        else:
            self._held.append(msg)

    def flush(self) -> bool:
        """Send held messages once matched; True when open."""
        if not self._open and self.publisher.get_subscription_count() >= self.min_subscribers:
            self._open = True
            if self._timer is not None:
                self._node.destroy_timer(self._timer)
                self._timer = None
            for msg in self._held:
                self.publisher.publish(msg)
            self._held.clear()
        return self._open


def declare_min_subscribers(node: Node) -> int:
    """The ``min_subscribers`` parameter (matched subscriptions before publishing)."""
    from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
    value = node.declare_parameter("min_subscribers", 1, ParameterDescriptor(
        description="hold published messages until this many subscriptions are matched "
                    "(the orchestrator sets 2: the consumer and the recorder)", read_only=True,
        integer_range=[IntegerRange(from_value=0, to_value=100, step=1)])).value
    return int(value)


DIAGNOSTICS_PERIOD_S = 1.0


def diagnostic_array(stamp: int, name: str, warn: bool, message: str,
                     values: dict[str, object], error: bool = False) -> DiagnosticArray:
    """One DiagnosticStatus (OK, WARN or ERROR) with key/value pairs, in a stamped array."""
    level = (DiagnosticStatus.ERROR if error else DiagnosticStatus.WARN if warn
             else DiagnosticStatus.OK)
    return _array(stamp, name, level, message, values)


def diagnostic_status(stamp: int, name: str, level: int, message: str,
                      values: dict[str, object]) -> DiagnosticArray:
    """One DiagnosticStatus of ``level`` (0 OK, 1 WARN, 2 ERROR), in a stamped array."""
    return _array(stamp, name, bytes([level]), message, values)


def _array(stamp: int, name: str, level: bytes, message: str, values: dict[str, object]
           ) -> DiagnosticArray:
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id="heli-sil")
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    array = DiagnosticArray(status=[status])
    array.header.stamp = to_time(stamp)
    return array


def declare_settings(node: Node, settings: dict[str, tuple[object, str]]) -> dict[str, Any]:
    """Declare ``{name: (default, description)}`` as read-only parameters; their values."""
    from rcl_interfaces.msg import ParameterDescriptor
    return {name: node.declare_parameter(name, default, ParameterDescriptor(
        description=text, read_only=True)).value for name, (default, text) in settings.items()}


def log_lines(node: Node, warnings: list[str], errors: tuple[str, ...] | list[str] = ()
              ) -> None:
    """Log each warning and error line (the pure code returns what to say)."""
    for text in warnings:
        node.get_logger().warn(text)
    for text in errors:
        node.get_logger().error(text)


class GraphNotReady(HeliSilError):
    """The endpoints a node waits for at start were not all matched within its bound."""


def wait_for_matches(node: Node, executor: Executor, wanted: dict[str, tuple[Any, int]],
                     timeout_s: float) -> None:
    """Spin until each endpoint of ``wanted`` ({label: (endpoint, count)}) is matched.

    A publisher counts its subscriptions, a subscription its publishers (GraphNotReady after
    ``timeout_s``).
    """
    deadline = time.monotonic() + float(timeout_s)
    while True:
        have = {label: (ep.get_subscription_count() if hasattr(ep, "get_subscription_count")
                        else ep.get_publisher_count(), want)
                for label, (ep, want) in wanted.items()}
        missing = {label: hw for label, hw in have.items() if hw[0] < hw[1]}
        if not missing:
            return
        if time.monotonic() > deadline:
            raise GraphNotReady(f"graph not ready after {timeout_s} s; matched (have, want): "
                                f"{missing} (the node's min_* parameters say what it waits "
                                "for; is the rest of the graph running on this domain?)")
        executor.spin_once(timeout_sec=0.02)


def linger(node: Node, executor: Executor, seconds: float) -> None:
    """Keep the node's endpoints up (spinning) for ``seconds`` or until Ctrl-C / shutdown."""
    end = time.monotonic() + seconds
    try:
        while node.context.ok() and time.monotonic() < end:
            executor.spin_once(timeout_sec=min(0.1, max(0.0, end - time.monotonic())))
    except (KeyboardInterrupt, ExternalShutdownException, RCLError):
        pass  # the stop it waited for


def make_executor() -> Executor:
    """The executor every node uses: rclpy's C++ EventsExecutor, driven by spin_once.

    It roughly halves the per-message overhead of the SingleThreadedExecutor on this kind of
    machine (ROS_NOTES); its spin() can hang in Jazzy, spin_once works, so loops call that.
    """
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def spin_until_shutdown(node: Node, until: Callable[[], bool] = lambda: False) -> None:
    """spin() built from spin_once (see make_executor), or until ``until()``."""
    executor = make_executor()
    executor.add_node(node)
    try:
        while node.context.ok() and not until():
            try:
                executor.spin_once(timeout_sec=0.1)
            except RCLError:
                if node.context.ok():
                    raise
                break  # SIGINT shut the context down while a callback ran: that is the stop
    finally:
        executor.remove_node(node)


def publish_unless_shut_down(node: Node, publisher: Any, msg: object) -> None:
    """Publish from a timer; after SIGINT the context may already be gone: then skip."""
    if not node.context.ok():
        return
    try:
        publisher.publish(msg)
    except RCLError:
        if node.context.ok():
            raise


def wait_until_acknowledged(node: Node, timeout_s: float = 2.0) -> None:
    """Let reliable subscribers (the recorder) acknowledge everything before the node exits.

    A reliable writer that exits loses the samples a slow reader has not yet taken.
    """
    from rclpy.duration import Duration
    for pub in list(node.publishers):
        try:
            pub.wait_for_all_acked(Duration(seconds=timeout_s))
        except Exception:  # the context may already be shut down after SIGINT
            return


class SampleCpu:
    """The CPU time of the process per sample, from its first sample to its last.

    Start-up and shutdown are left out, so the figure is the node's own cost of a sample
    (what ``heli-sil bench`` reports per node). ``tick()`` once per sample handled.
    """

    MARK = "cpu per sample:"  # the line a node says at exit (a person reads it)

    def __init__(self) -> None:
        self.samples = 0
        self._first: float | None = None
        self._last = 0.0

    def tick(self, samples: int = 1) -> None:
        """``samples`` handled (a node that handles many at once, the reference, says so)."""
        now = time.process_time()
        if self._first is None:
            self._first = now
        self._last = now
        self.samples += samples

    def absorb(self, run: SampleCpu) -> None:
        """Count a later window's samples (``run``: one run's) into this one, as if ticked."""
        if run._first is None:
            return
        if self._first is None:
            self._first = run._first
        self._last = run._last
        self.samples += run.samples

    def per_sample_us(self) -> float | None:
        """CPU µs per sample from the first sample to the last; None before two samples."""
        if self._first is None or self.samples < 2:
            return None
        return (self._last - self._first) / (self.samples - 1) * 1e6

    def line(self, name: str) -> str:
        """``cpu per sample: <name> <us> us over <n> samples`` (nothing measured: n = 0)."""
        per = self.per_sample_us()
        if per is None:
            return f"{self.MARK} {name} nan us over {self.samples} samples"
        return f"{self.MARK} {name} {per:.1f} us over {self.samples} samples"


def run_node(factory: Callable[[], Node], spin: Callable[[Node], int | None] | None = None
             ) -> int:
    """Jazzy main(): init, build, spin until Ctrl-C or shutdown, clean up; exit code.

    A parameter rejected while building (by rclpy's ranges or the core's checks) is reported
    and gives exit code 2, a graph that was not ready in time (GraphNotReady) exit code 1;
    ``spin`` may return an exit code of its own (the plant's fault).
    """
    take_realtime_priority()  # a real-time run's nodes go first where allowed (heli_sil.process)
    rclpy.init(args=sys.argv)
    node: Node | None = None
    code = 0
    try:
        node = factory()
        code = (spin or spin_until_shutdown)(node) or 0
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, ParameterException) as err:
        print(f"error: rejected parameter: {err}", file=sys.stderr, flush=True)
        code = 2
    except GraphNotReady as err:
        print(f"error: {err}", file=sys.stderr, flush=True)
        code = 1
    finally:
        if node is not None:
            cpu = getattr(node, "cpu", None)
            if isinstance(cpu, SampleCpu):
                print(cpu.line(node.get_name()), flush=True)
            wait_until_acknowledged(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
