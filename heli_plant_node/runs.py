"""The plant's runs in a persistent graph (contract.run_protocol), on the conductor's orders.

Reset builds the run's state as a freshly started plant would (contract.plant_loop.new_run);
go runs it; stop ends it where it is; after the run's last sample (or a fault, or the stop)
the plant reports done with its RunSummary (which it also publishes on the graph's
/heli_plant/run_summary). What this needs of the node is ``RunHost``, the boundary: this
module never reads the node's fields.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Protocol

from rclpy.executors import Executor
from rclpy.node import Node

from heli_sil.contract.run_protocol import Outcome, RunOrder
from heli_sil.contract.run_summary import RunSummary
from heli_sil.ros.run_link import RunLink, Tally


class RunHost(Protocol):
    """What the plant node does for a persistent graph's runs."""

    def reset_run(self, order: RunOrder) -> None:
        """Build the state of ``order``'s run (ConfigError: refused)."""

    def run_one(self, executor: Executor, stopped: Callable[[], bool]
                ) -> tuple[Outcome, RunSummary]:
        """Run the samples until the end, a fault or ``stopped()``: (outcome, summary)."""


class PlantRuns:
    """Serves a persistent graph's runs: waits for a go order, runs, reports done."""

    def __init__(self, node: Node, tally: Tally, host: RunHost) -> None:
        self._node, self._host = node, host
        self._go: int | None = None  # the run a go order asked to start
        self._stop: int | None = None  # the run a stop order asked to end
        self.link = RunLink(node, tally, self._reset, go=self._on_go, stop=self._on_stop)

    def _reset(self, order: RunOrder) -> None:
        self._host.reset_run(order)
        self._go = self._stop = None

    def _on_go(self, order: RunOrder) -> None:
        self._go = order.run_id

    def _on_stop(self, order: RunOrder) -> None:
        self._stop = order.run_id

    def _stopped(self, run_id: int) -> bool:
        return not self._node.context.ok() or self._stop == run_id

    def serve(self, executor: Executor) -> int:
        """Until shut down (0): wait for a go order, run, report done."""
        while self._node.context.ok():
            executor.spin_once(timeout_sec=0.1)
            if self._go is None:
                continue
            run_id, self._go = self._go, None
            outcome, summary = self._host.run_one(executor, partial(self._stopped, run_id))
            self.link.finish(summary, outcome)
        return 0
