"""The plant's watch of /voltages writers' lifecycles: leaving active releases the interface.

A controller names itself in header.frame_id; a lifecycle one publishes the standard
``<name>/transition_event``. One that is not a lifecycle node never does, and hands over by
falling silent (heli_sil.contract.commands). What this needs of the node is a place for the
subscriptions and ``release``: it never reads the node's fields.
"""

from __future__ import annotations

from collections.abc import Callable

from lifecycle_msgs.msg import State, TransitionEvent
from rclpy.node import Node

from heli_sil.contract.ownership import NODE_NAME


class WriterWatch:
    """Follows each command writer's transitions: ``release(writer)`` once it leaves active."""

    def __init__(self, node: Node, release: Callable[[str], None]) -> None:
        self._node, self._release = node, release
        self._watched: set[str] = set()  # writers whose lifecycle events we follow

    def follow(self, writer: str) -> None:
        """Follow ``writer`` from now on (once; a name that is no node's is only noted)."""
        if writer in self._watched:
            return
        self._watched.add(writer)
        if not NODE_NAME.fullmatch(writer):
            return

        def on_event(event: TransitionEvent) -> None:
            if event.start_state.id == State.PRIMARY_STATE_ACTIVE:
                self._release(writer)
        self._node.create_subscription(
            TransitionEvent, f"/{writer.lstrip('/')}/transition_event", on_event, 10)
