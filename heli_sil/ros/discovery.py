"""Waiting for DDS discovery: the rule (pure, time passed in) and the node that applies it.

A new participant learns the graph over a while: on a loaded 2-core machine a fixed 2 s wait
listed 5, 4, 0 and 0 of a running graph's nodes. So the inspection verbs (heli_sil.ros.
introspect, the swap) wait until what they ask for is found, or until no new endpoint has
appeared for ``quiet_s``, within ``--spin-time``; finding nothing in that time is an answer
of its own ("no nodes on ROS domain 3 after 5.0 s"), with a non-zero exit.
"""

from __future__ import annotations

import enum
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from heli_sil.ros.dds import (
    inspection_env,
    participant_environment,
    remove_broken_shm_ports,
)

# No new endpoint for this long: discovery has settled. Longer than Fast DDS's periods of
# 3 s (a participant's announcement, and the heartbeat of the reliable writers that carry
# endpoints): a discovery message lost on a loaded machine is sent again within one period.
# 2 s was not: a CI run's `topic list` answered with one participant's first few topics, the
# rest of the graph unseen.
QUIET_S = 3.5
HINT = "is a graph running there? `heli-sil run` prints its domain"


class Verdict(enum.Enum):
    """Where a wait for discovery stands."""

    WAIT = "wait"
    FOUND = "found"  # what was asked for is there (and, unless asked at once, quiet)
    ABSENT = "absent"  # the bound passed without it


@dataclass(frozen=True)
class SettleRule:
    """When to stop waiting for discovery (``bound_s``: the verb's ``--spin-time``)."""

    bound_s: float
    quiet_s: float = QUIET_S

    def verdict(self, elapsed_s: float, quiet_for_s: float, found: bool,
                at_once: bool = False) -> Verdict:
        """After ``elapsed_s``, the probe unchanged for ``quiet_for_s``, ``found`` or not.

        ``at_once``: a named node or topic is enough as soon as it is there; a list waits
        until nothing new has come for ``quiet_s``. At the bound, what is there is the answer.
        """
        if found and (at_once or quiet_for_s >= self.quiet_s):
            return Verdict.FOUND
        if elapsed_s >= self.bound_s:
            return Verdict.FOUND if found else Verdict.ABSENT
        return Verdict.WAIT


class InspectionNode:
    """An rclpy context and node on one domain, and waits on its discovery."""

    def __init__(self, domain_id: int | None, spin_time_s: float) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        self.domain = domain_id if domain_id is not None else int(
            os.environ.get("ROS_DOMAIN_ID", 0))
        remove_broken_shm_ports()  # a killed node's half-made port would hang create_node
        with participant_environment(inspection_env(dict(os.environ))):  # never holds the
            rclpy.init(context=self.context, domain_id=self.domain)  # graph up (dds)
            self.node = rclpy.create_node(f"heli_sil_cli_{os.getpid()}", context=self.context,
                                          start_parameter_services=False)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.rule = SettleRule(spin_time_s)

    def settle(self, probe: Callable[[], Any], found: Callable[[Any], bool] = bool,
               at_once: bool = False, bound_s: float | None = None) -> tuple[Verdict, Any]:
        """Spin until ``SettleRule`` says discovery has settled on ``probe()``; its value.

        ``found(value)`` says whether the value holds what was asked for (default: anything);
        ``bound_s``: a shorter bound than ``--spin-time`` (a verb's own ``--timeout``).
        """
        rule = self.rule if bound_s is None or bound_s >= self.rule.bound_s else SettleRule(
            bound_s, self.rule.quiet_s)
        start = last_change = time.monotonic()
        value = probe()
        while True:
            now = time.monotonic()
            verdict = rule.verdict(now - start, now - last_change, found(value), at_once)
            if verdict is not Verdict.WAIT:
                return verdict, value
            self.spin_for(0.1)
            if (current := probe()) != value:
                value, last_change = current, time.monotonic()

    def nothing(self, what: str) -> str:
        """The line for a verb that found nothing: what, the domain, the wait, the hint."""
        return f"{what} on ROS domain {self.domain} after {self.rule.bound_s:.1f} s ({HINT})"

    def node_names(self) -> set[str]:
        """The fully qualified names of the other nodes discovered so far."""
        own = self.node.get_name()
        return {f"{ns.rstrip('/')}/{name}" for name, ns in
                self.node.get_node_names_and_namespaces() if name != own}

    def spin_for(self, seconds: float) -> None:
        """Process events for a while (discovery, messages)."""
        end = time.monotonic() + seconds
        while (remaining := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))

    def wait(self, future: Any, timeout_s: float) -> Any:
        """Spin until ``future`` is done (or the timeout); with None, just spin that long."""
        end = time.monotonic() + timeout_s
        while (future is None or not future.done()) and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(end - time.monotonic(), 0.0)))
        return future.result() if future is not None and future.done() else None

    def close(self) -> None:
        """Leave the domain."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
