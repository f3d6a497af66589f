"""The plant's watch of writers: of /voltages, and foreign ones on the graph's other topics.

A /voltages writer leaving active releases the interface; a writer on /reference,
/joint_states or /clock that is not the graph's own is an error (``check_writers``).

A controller names itself in header.frame_id; a lifecycle one publishes the standard
``<name>/transition_event``. One that is not a lifecycle node never does, and hands over by
falling silent (heli_sil.contract.commands). What this needs of the node is a place for the
subscriptions and ``release``: it never reads the node's fields.
"""

from __future__ import annotations

from collections.abc import Callable

from lifecycle_msgs.msg import State, TransitionEvent
from rclpy.node import Node

from heli_sil.contract.graph_writers import OWN_WRITERS, foreign_writers
from heli_sil.contract.ownership import NODE_NAME
from heli_sil.contract.plant_loop import SampleLoop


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


def check_writers(node: Node, loop: SampleLoop, say: Callable[[], None]) -> None:
    """Writers on the graph's topics that are not its own, into ``loop``.

    heli_sil.contract.graph_writers says which; each is logged once (ERROR), and ``say()``
    (the plant's status) is called at once on a change.
    """
    writers = {topic: [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                       for i in node.get_publishers_info_by_topic(topic)]
               for topic in OWN_WRITERS}
    found = foreign_writers(writers)
    if found == loop.foreign:
        return
    loop.foreign = found
    for text in found:
        if text not in loop.foreign_seen:
            loop.foreign_seen.append(text)
            node.get_logger().error(text)
    say()
