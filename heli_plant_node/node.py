"""PlantNode: owns simulated time, publishes /clock and /joint_states, applies /voltages.

At a run's end it logs its summary's line, publishes the RunSummary on /heli_plant/run_summary
and writes it to the orchestrator's file. Scheduling and I/O only (docs/graph.md): physics in
heli_core.plant; settings, rules, steps, status and reports in heli_sil.contract
(plant_settings, plant_loop, plant_schedule); the executor's waits in .schedule, the writers'
watch in .writers, a persistent graph's orders in .runs. A PlantFault stops it: exit code 3.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.executors import Executor
from rclpy.node import Node

from heli_core.scenario import LoadedScenario
from heli_plant_node.endpoints import PlantEndpoints
from heli_plant_node.runs import PlantRuns
from heli_plant_node.schedule import SampleDriver
from heli_plant_node.writers import WriterWatch, check_writers
from heli_sil.contract import graph as g
from heli_sil.contract import plant_loop as report
from heli_sil.contract.graph_writers import CHECK_PERIOD_S
from heli_sil.contract.plant_schedule import PlantSchedule, Said
from heli_sil.contract.plant_settings import SETTINGS, PlantSettings
from heli_sil.contract.run_protocol import Outcome, RunOrder
from heli_sil.contract.run_summary import RunSummary, run_started, summary_for_orchestrator
from heli_sil.process import console_script
from heli_sil.ros import common as ros
from heli_sil.ros.run_link import Tally, declare_run_link
from heli_sil.ros.scenario_parameters import ScenarioParameters

EXIT_FAULT = 3  # the plant stopped on a PlantFault


class PlantNode(Node):
    """The helicopter as a node."""

    def __init__(self) -> None:
        super().__init__(g.PLANT.name)
        self.params = ScenarioParameters(self, g.PLANT.parameters, read_only=g.PLANT.read_only)
        p = ros.declare_settings(self, SETTINGS)
        self.session, self.tally = declare_run_link(self), Tally(subscribed=(g.VOLTAGES,))
        self._startup = dict(p)  # each persistent run's settings go over these, not the last's
        self._matched = False  # every endpoint matched once (the first run waits for it)
        self.start_run(self.params.loaded, p)
        self.cpu = ros.SampleCpu()
        self.io = PlantEndpoints(self, self.tally, self.settings, self._on_command)
        self.create_timer(ros.DIAGNOSTICS_PERIOD_S, self.publish_diagnostics)
        say = self.publish_diagnostics
        self.create_timer(CHECK_PERIOD_S, lambda: check_writers(self, self.loop, say))
        self.publishing = not self.session  # diagnostics: only while a run is on (session)
        self._writers = WriterWatch(self, lambda writer: self.arbiter.release(writer))

    def start_run(self, loaded: LoadedScenario, values: dict[str, Any]) -> None:
        """One run's plant, command rules and schedule (contract.plant_loop.new_run)."""
        self.settings = settings = PlantSettings.of(values)  # ConfigError: refused
        self.mode, self._run_start = settings.mode, time.monotonic()
        self.samples, self.n_samples, self.arbiter, self.loop = report.new_run(loaded, settings)
        self.schedule = PlantSchedule(self.loop, self.samples, settings)
        self.run_cpu = ros.SampleCpu()  # this run's; into ``cpu`` (the process's) at its end

    def reset_run(self, order: RunOrder) -> None:
        """A persistent run's scenario and settings over the start-up ones (ConfigError)."""
        settings = order.settings(self.get_name())
        self.start_run(self.params.for_run(order.scenario_file, settings),
                       {**self._startup, **{k: v for k, v in settings.items()
                                            if k in SETTINGS}})

    def run_one(self, executor: Executor, stopped: Callable[[], bool]
                ) -> tuple[Outcome, RunSummary]:
        """One persistent run (heli_plant_node.runs.RunHost): its outcome and summary."""
        if not self._matched:  # the first run: every endpoint of the graph matched
            ros.wait_for_matches(self, executor, self.io.matches, self.settings.startup_timeout_s)
            self._matched = True
        self.publishing = True
        outcome = self.run_samples(executor, stopped)
        if outcome is not Outcome.FAULT:
            self.publish_diagnostics()  # the run's last status (a fault sent its own)
        self.publishing = False
        return outcome, self.summary

    def publish_diagnostics(self) -> None:
        """The plant's /diagnostics status (in a session, only while a run is on)."""
        if self.publishing:
            self.io.status(self.samples.stamp_ns(self.loop.plant.step_index), *report.status(
                self.mode, time.monotonic() - self._run_start, self.loop))

    def _on_command(self, data: bytes) -> None:
        self.tally.received[g.VOLTAGES] += 1
        if (refused := report.receive_command(self.arbiter, self.samples, data)) is not None:
            ros.log_lines(self, self.loop.once(f"reject-{refused[0]}", refused[1]))
        if self.arbiter.owner:  # a lifecycle owner leaving active releases the interface
            self._writers.follow(self.arbiter.owner)

    def _publish_state(self, k: int) -> Said:
        self.io.state(self.schedule.going_out(k), self.loop.plant.angles_rad.tolist())
        said = self.schedule.published(k, time.monotonic())
        self.run_cpu.tick()
        return said

    def _say(self, said: Said) -> None:
        ros.log_lines(self, said.warnings, said.errors)
        if said.report:  # an ERROR, a timeout or its end, a rest or its end: now, not at the tick
            self.publish_diagnostics()

    def run(self) -> int:
        """The run, its summary line, the exit code (EXIT_FAULT after a fault); a session's."""
        (executor := ros.make_executor()).add_node(self)
        try:
            if self.session:  # runs on the conductor's orders (heli_sil.contract.run_protocol)
                return PlantRuns(self, self.tally, self).serve(executor)
            ros.wait_for_matches(self, executor, self.io.matches, self.settings.startup_timeout_s)
            run_started()  # before the first state (contract.run_summary.not_started_file)
            self.run_samples(executor, lambda: not self.context.ok())
            ros.linger(self, executor, self.settings.linger_s)  # readers take the rest
            return EXIT_FAULT if self.loop.fault is not None else 0
        finally:
            executor.remove_node(self)

    def run_samples(self, executor: Executor, stopped: Callable[[], bool]) -> Outcome:
        """Step the run's samples until its end, a fault or ``stopped()``; its outcome."""
        self.get_logger().info(f"graph ready; running {self.n_samples} samples in {self.mode}")
        self._run_start = time.monotonic()
        self.schedule.start(self._run_start)
        outcome = SampleDriver(executor, self.schedule, self._publish_state, self._say, stopped,
                               self.context.ok).run(self.n_samples)
        if outcome is Outcome.STOPPED:
            print(f"interrupted at t = {self.loop.plant.time_s:.2f} s", flush=True)
        self.summary = report.summary_of(self.loop, time.monotonic() - self._run_start,
                                         self.run_cpu.per_sample_us())
        self.cpu.absorb(self.run_cpu)
        line = self.summary.line()
        (self.get_logger().info if self.context.ok() else print)(line)  # rosout gone
        self.io.summary(self.summary)
        if not self.session:
            summary_for_orchestrator(self.summary)  # for the orchestrator that started us
        return Outcome.FAULT if self.loop.fault is not None else outcome


def main() -> int:
    """Console script ``heli_plant_node``."""
    return ros.run_node(PlantNode, spin=PlantNode.run)  # type: ignore[arg-type]


console = console_script(main)  # the console script heli_plant_node (heli_sil.process)
