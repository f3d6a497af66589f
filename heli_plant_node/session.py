"""The plant in a session (heli_sil.contract.session): a run starts on the conductor's orders.

Reset builds the run's state as a freshly started plant would (contract.plant.new_run); go
runs it; stop ends it where it is; after the run's last sample (or a fault, or the stop) the
plant sends the run's last status and reports done with its summary line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rclpy.executors import Executor

from heli_sil.contract import plant as report
from heli_sil.contract.session import RunOrder
from heli_sil.ros import common as ros
from heli_sil.ros.session import SessionLink

if TYPE_CHECKING:
    from heli_plant_node.node import PlantNode


class PlantSession:
    """Serves a session's runs with ``node``'s loop."""

    def __init__(self, node: PlantNode) -> None:
        self.node = node
        self._startup = dict(node.p)  # each run's settings go over these, not the last run's
        self._go: int | None = None  # the run a go order asked to start
        self._stop: int | None = None  # the run a stop order asked to end
        self.link = SessionLink(node, node.tally, self._reset, go=self._on_go,
                                stop=self._on_stop)

    def _reset(self, order: RunOrder) -> None:
        """The run's scenario and settings over the start-up ones (ConfigError if refused)."""
        n = self.node
        settings = order.settings(n.get_name())
        n.start_run(n.params.for_run(order.scenario_file, settings),
                     {**self._startup, **{k: v for k, v in settings.items()
                                          if k in report.SETTINGS}})
        self._go = self._stop = None

    def _on_go(self, order: RunOrder) -> None:
        self._go = order.run_id

    def _on_stop(self, order: RunOrder) -> None:
        self._stop = order.run_id

    def serve(self, executor: Executor) -> int:
        """Wait for a go order, run, report done; until shut down (0)."""
        n, matched = self.node, False
        while n.context.ok():
            executor.spin_once(timeout_sec=0.1)
            if self._go is None:
                continue
            run_id, self._go = self._go, None
            if not matched:  # the first run: every endpoint of the graph matched
                ros.wait_for_matches(n, executor, n.matches, n.p["startup_timeout_s"])
                matched = True
            n.publishing = True
            outcome = n.run_samples(executor, lambda r=run_id: not n.context.ok()
                                    or self._stop == r)
            if outcome != "fault":
                n.publish_diagnostics()  # the run's last status (a fault sent its own)
            n.publishing = False
            self.link.finish(n.summary, outcome)
        return 0
