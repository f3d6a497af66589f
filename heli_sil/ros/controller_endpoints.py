"""A controller node's endpoints, and what it checks against the graph.

Its outputs: the commands (/voltages, the NNPD's /nnpd/nn_voltages too), held until their
readers are matched (``CommandOutput``), and /diagnostics (``StatusOutput``). An activation
through the lifecycle service (a swap, ``ros2 lifecycle set``) is refused while another
writer holds /voltages (ros2_control's rule, heli_sil.contract.ownership: the holder's
release, already sent by a swap, may take ``RELEASE_WAIT_S``), and completes only once every
expected subscriber of /voltages is matched: the plant steps on as soon as the swap returns,
and a command held for a late match would leave samples without one. Sleeping in the
transition is safe: matching runs on the middleware's threads, not the executor. A controller
started on its own on another host ends once the plant it answered has left (``PlantPresence``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import TransitionEvent
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from sensor_msgs.msg import JointState

from heli_sil.contract.cdr import JointStateEncoder
from heli_sil.contract.controller_loop import Command
from heli_sil.contract.graph import (
    CONTROLLERS,
    DIAGNOSTICS,
    JOINT_STATES,
    MOTOR_NAMES,
    NN_VOLTAGES,
    VOLTAGES,
)
from heli_sil.contract.ownership import Claims
from heli_sil.contract.run_protocol import RunOrder, Tally
from heli_sil.ros.common import (
    DIAGNOSTICS_PERIOD_S,
    MatchedPublisher,
    diagnostic_array,
    graph_qos,
    publish_unless_shut_down,
)

RELEASE_WAIT_S = 0.25  # activation: how long a holder's release (already sent) may take
POLL_S = 0.005


class CommandOutput:
    """The lifecycle publishers of a controller's commands: held until matched, then sent.

    ``min_subscribers`` of /voltages besides our own watch; ``min_nn_subscribers`` of
    /nnpd/nn_voltages, which only a law that declares it publishes.
    """

    def __init__(self, node: LifecycleNode, kind: str, min_subscribers: int,
                 min_nn_subscribers: int, tally: Tally) -> None:
        qos, publish = graph_qos(), node.create_lifecycle_publisher
        self._encoder = JointStateEncoder(MOTOR_NAMES, "effort", node.get_name())
        self._tally = tally
        # +1: our own /voltages subscription is matched to our publisher too
        self._volts = MatchedPublisher(node, publish(JointState, VOLTAGES, qos),
                                       min_subscribers + 1)
        self._nn = MatchedPublisher(node, publish(JointState, NN_VOLTAGES, qos),
                                    min_nn_subscribers) if (
            NN_VOLTAGES in CONTROLLERS[kind].publishes) else None
        self.publishers = [p for p in (self._volts, self._nn) if p is not None]

    def send(self, command: Command | None) -> None:
        """Publish the command (raw CDR) and, with the NN's, each motor's half of its part."""
        if command is None:
            return
        self._volts.publish(self._encoder.encode(command.stamp_ns, command.volts.tolist()))
        self._tally.published[VOLTAGES] += 1
        if self._nn is not None:
            half = 0.5 * command.nn_volts
            self._nn.publish(self._encoder.encode(command.stamp_ns, (half, half)))
            self._tally.published[NN_VOLTAGES] += 1


Report = tuple[int, bool, str, dict[str, object]]  # stamp, warn, message, values


class StatusOutput:
    """/diagnostics every DIAGNOSTICS_PERIOD_S of wall time; in a session, from go to end.

    ``report()`` gives the status: (stamp of the newest state, warn, message, values).
    """

    def __init__(self, node: Node, tally: Tally, session: bool,
                 report: Callable[[], Report]) -> None:
        self._node, self._tally, self._report = node, tally, report
        self.publishing = not session
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, graph_qos())
        node.create_timer(DIAGNOSTICS_PERIOD_S, self.publish)

    def publish(self) -> None:
        """One status, if publishing."""
        if not self.publishing:
            return
        stamp, warn, message, values = self._report()
        self._tally.published[DIAGNOSTICS] += 1
        publish_unless_shut_down(self._node, self._pub, diagnostic_array(
            stamp, f"{self._node.get_name()}: law", warn, message, values))

    def go(self, order: RunOrder) -> None:
        """A session's run is on."""
        self.publishing = True

    def end(self, order: RunOrder) -> None:
        """Stop publishing for the run: its last status, then silence until the next."""
        if self.publishing:
            self.publish()
            self.publishing = False


class Handover:
    """The other controllers' lifecycle events, and the checks of an activation.

    ``on_event(peer, label)`` gets each peer's new lifecycle state (the node feeds its
    rules with it). ``refused``: why the last activation was refused (None: it was not).
    """

    def __init__(self, node: Node, claims: Claims, on_event: Callable[[str, str], None],
                 timeout_s: float) -> None:
        self._node, self._claims, self._on_event = node, claims, on_event
        self.timeout_s = timeout_s
        self._subs: dict[str, object] = {}
        self.refused: str | None = None

    def subscribe(self) -> None:
        """Follow the other controllers' ``transition_event``."""
        for peer in sorted(self._claims.peers):
            self._subs[peer] = self._node.create_subscription(
                TransitionEvent, f"/{peer}/transition_event",
                partial(self._on_transition, peer), 10)

    def _on_transition(self, peer: str, event: TransitionEvent) -> None:
        self._on_event(peer, event.goal_state.label)

    def admit(self, publishers: Sequence[MatchedPublisher], check: bool) -> bool:
        """Whether the activation may go on: nobody holds /voltages, the commands are heard.

        ``check`` False (autostart, a session's reset): admitted without a check.
        """
        if check and (refusal := self._claim()) is not None:
            self.refused = refusal
            self._node.get_logger().error(f"activation refused: {refusal}")
            return False
        if check and not self._heard(publishers):
            return False
        self.refused = None
        return True

    def _claim(self) -> str | None:
        """Why the command interface cannot be claimed now (after waiting for a release)."""
        deadline = time.monotonic() + RELEASE_WAIT_S
        while True:
            self._take_transitions()
            refusal, may_change = self._claims.verdict()
            if refusal is None or not may_change or time.monotonic() > deadline:
                return refusal
            time.sleep(POLL_S)

    def _take_transitions(self) -> None:
        """Take the lifecycle events already received (the executor is busy with us).

        A swap deactivates the holder before it activates us; the holder's event left
        before its answer to the swap, but may still wait in our subscription's queue. The
        executor's own take (rclpy.executors.Executor._take_subscription), done here.
        """
        for peer, sub in self._subs.items():
            with sub.handle:  # type: ignore[attr-defined]
                while (taken := sub.handle.take_message(  # type: ignore[attr-defined]
                        TransitionEvent, False)) is not None:
                    self._on_event(peer, taken[0].goal_state.label)

    def _heard(self, publishers: Sequence[MatchedPublisher]) -> bool:
        deadline = time.monotonic() + self.timeout_s
        while not all(p.flush() for p in publishers):
            if time.monotonic() > deadline:
                counts = {p.publisher.topic_name: (p.publisher.get_subscription_count(),
                                                   p.min_subscribers) for p in publishers}
                self._node.get_logger().error(
                    f"activation refused: after {self.timeout_s} s the matched "
                    f"subscriptions (have, want) are {counts}; commands would not be heard")
                return False
            time.sleep(POLL_S)
        return True


class PlantPresence:
    """Whether the /joint_states publisher once matched has gone (checked at 2 Hz)."""

    PERIOD_S = 0.5

    def __init__(self, node: Node) -> None:
        self._node = node
        self._seen, self._checked_at = False, 0.0

    def left(self) -> bool:
        """The plant was matched and is gone (said once in the log)."""
        now = time.monotonic()
        if now - self._checked_at < self.PERIOD_S:
            return False
        self._checked_at = now
        plants = self._node.count_publishers(JOINT_STATES)
        self._seen = self._seen or plants > 0
        if self._seen and plants == 0:
            self._node.get_logger().info("the plant has left the graph (its run ended, or the "
                                         "link to it is lost); ending")
            return True
        return False
