"""A node's side of a persistent graph: orders in, reports out (heli_sil.contract.run_protocol).

Every node of a session graph (parameter ``session: true``) holds one RunLink. Orders are
idempotent: the conductor repeats an order until every node has answered it, so a node
answers a repeated order again without doing its work twice.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_msgs.msg import String

from heli_core.config import ConfigError
from heli_sil.contract.run_protocol import (
    RUN_TOPIC,
    STATUS_TOPIC,
    Action,
    Outcome,
    RunOrder,
    RunProtocolError,
    RunStatus,
    State,
    Tally,
)
from heli_sil.contract.run_summary import RunSummary
from heli_sil.ros.common import graph_qos

RUN_QOS_DEPTH = 100
__all__ = ["RunLink", "Tally", "declare_run_link"]


def declare_run_link(node: Node) -> bool:
    """The read-only ``session`` parameter: True makes the node wait for run orders."""
    return bool(node.declare_parameter("session", False, ParameterDescriptor(
        description="true: the node stays up across runs and waits for the conductor's "
                    f"orders on {RUN_TOPIC} (heli_sil.contract.run_protocol); false: one run from "
                    "its parameters", read_only=True)).value)


class RunLink:
    """A node's side of the protocol: tracks the current run, answers repeats, reports.

    The node gives its hooks: ``reset(order)`` rebuilds its state for a new run (a
    ConfigError is reported as an error and the run is not taken), ``go``, ``stop`` and
    ``end`` (stop publishing for the run) act on the current run; ``close(order)`` is the
    recorder's (finish the bag), its text goes into the ``closed`` report. ``finish`` is the
    plant's: its run ended, with the RunSummary and outcome every later ``done`` repeats.
    """

    def __init__(self, node: Node, tally: Tally, reset: Callable[[RunOrder], object],
                 go: Callable[[RunOrder], None] | None = None,
                 stop: Callable[[RunOrder], None] | None = None,
                 end: Callable[[RunOrder], None] | None = None,
                 close: Callable[[RunOrder], str] | None = None) -> None:
        self._node, self.tally = node, tally
        self._reset, self._go, self._stop, self._end, self._close = reset, go, stop, end, close
        self.run_id: int | None = None
        self._went = False  # the current run's go came (a repeated go does nothing)
        self._summary: RunSummary | None = None
        self._outcome = Outcome.NONE
        qos = graph_qos(RUN_QOS_DEPTH)
        self._pub = node.create_publisher(String, STATUS_TOPIC, qos)
        node.create_subscription(String, RUN_TOPIC, self._receive, qos)

    def _receive(self, msg: String) -> None:
        try:
            order = RunOrder.from_json(msg.data)
        except RunProtocolError as err:
            self._node.get_logger().error(f"ignoring a malformed run order: {err}")
            return
        if order.action is Action.RESET:
            self._on_reset(order)
        elif order.run_id != self.run_id:
            return  # not the run this node was reset for
        elif order.action is Action.CLOSE:
            if self._close is not None:
                self.report(RunStatus(self._node.get_name(), order.run_id, State.CLOSED,
                                      detail=self._close(order)))
        elif order.action is Action.GO:
            if not self._went:
                self._went = True
                self._call(self._go, order)
        elif order.action is Action.STOP:
            self._call(self._stop, order)
        else:  # END
            self._call(self._end, order)
            self.report(self.tally.report(self._node.get_name(), order.run_id, State.DONE,
                                          outcome=self._outcome, summary=self._summary))

    @staticmethod
    def _call(hook: Callable[[RunOrder], None] | None, order: RunOrder) -> None:
        if hook is not None:
            hook(order)

    def _on_reset(self, order: RunOrder) -> None:
        if order.run_id != self.run_id:  # a repeat of the current reset is only answered
            try:
                self._reset(order)
            except ConfigError as err:
                self.error(order.run_id, f"rejected run settings: {err}")
                return
            self.run_id, self._summary, self._outcome = order.run_id, None, Outcome.NONE
            self._went = False
            self.tally.reset()
        ready = self.tally.report(self._node.get_name(), order.run_id, State.READY)
        self.report(dataclasses.replace(ready, matched=self._matched(),
                                        serving=self._serving()))

    def _matched(self) -> dict[str, int]:
        """Matched publishers per subscribed topic (the reader's own view)."""
        return _per_topic((s.topic_name, s.get_publisher_count())
                          for s in self._node.subscriptions)

    def _serving(self) -> dict[str, int]:
        """Matched subscriptions per published topic (the writer's own view)."""
        return _per_topic((p.topic_name, p.get_subscription_count())
                          for p in self._node.publishers)

    def finish(self, summary: RunSummary, outcome: Outcome) -> None:
        """The plant's run ended: report done (and repeat this on every end order)."""
        assert self.run_id is not None
        self._summary, self._outcome = summary, outcome
        self.report(self.tally.report(self._node.get_name(), self.run_id, State.DONE,
                                      outcome=outcome, summary=summary))

    def report(self, status: RunStatus) -> None:
        """Send a report to the conductor."""
        self._pub.publish(String(data=status.to_json()))

    def error(self, run_id: int, text: str) -> None:
        """Report that the node cannot do what run ``run_id`` asks (and log it)."""
        self._node.get_logger().error(f"run {run_id}: {text}")
        self.report(RunStatus(self._node.get_name(), run_id, State.ERROR, detail=text))


def _per_topic(counts: Iterable[tuple[str, int]]) -> dict[str, int]:
    """The largest count per topic (a node may hold several endpoints of one topic)."""
    out: dict[str, int] = {}
    for topic, n in counts:
        out[topic] = max(out.get(topic, 0), n)
    return out
