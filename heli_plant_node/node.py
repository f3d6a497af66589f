"""PlantNode: owns simulated time, publishes /clock and /joint_states, applies /voltages.

At the end of every run it logs its summary's line and publishes the RunSummary
(heli_sil.contract.run_summary) on /heli_plant/run_summary: the orchestrator learns from it that
the run is over.

Scheduling and I/O only (docs/graph.md): physics in heli_core.plant; command rules, steps,
pacing, reports in heli_sil.contract; a persistent graph's orders in heli_plant_node.runs.
``lockstep``: state k steps once answered (or after ``lockstep_wait_s``, 1/20 of it after
an unanswered one, or a stop); ``realtime``: 100 Hz from the first answer on. A PlantFault
stops it: exit code 3.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, TransitionEvent
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from heli_core.scenario import LoadedScenario
from heli_plant_node.runs import PlantRuns
from heli_sil.contract import cdr
from heli_sil.contract import graph as g
from heli_sil.contract import plant_loop as report
from heli_sil.contract.ownership import NODE_NAME
from heli_sil.contract.run_protocol import RunOrder
from heli_sil.contract.run_summary import RunSummary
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
        p = ros.declare_settings(self, report.SETTINGS)
        self.session, self.tally = declare_run_link(self), Tally(subscribed=(g.VOLTAGES,))
        self._startup = dict(p)  # each persistent run's settings go over these, not the last's
        self._matched = False  # every endpoint matched once (the first run waits for it)
        self.start_run(self.params.loaded, p)
        self.cpu, qos = ros.SampleCpu(), ros.graph_qos()
        self._diag_pub = self.create_publisher(DiagnosticArray, g.DIAGNOSTICS, qos)
        self.create_timer(ros.DIAGNOSTICS_PERIOD_S, self.publish_diagnostics)
        self._clock_pub = self.create_publisher(Clock, g.CLOCK, qos)
        self._state_pub = self.create_publisher(JointState, g.JOINT_STATES, qos)
        self._state_cdr = cdr.JointStateEncoder(g.JOINT_NAMES, "position")
        self._summary_pub = self.create_publisher(String, g.RUN_SUMMARY, ros.graph_qos(
            g.LATCHED[g.RUN_SUMMARY], DurabilityPolicy.TRANSIENT_LOCAL))
        self._command_sub = self.create_subscription(JointState, g.VOLTAGES, self._on_command, qos,
                                                     raw=True)  # CDR in and out: contract.cdr
        self.matches = {"/joint_states": (self._state_pub, ros.declare_min_subscribers(self)),
                        "/clock": (self._clock_pub, int(p["min_clock_subscribers"])),
                        "/voltages": (self._command_sub, int(p["min_command_publishers"]))}
        self.publishing = not self.session  # diagnostics: only while a run is on (session)
        self._stopped: Callable[[], bool] = lambda: False  # run_samples' stop (a wait's too)
        self._said_once_published: list[str] = []  # log lines that wait for the next state
        self._watched: set[str] = set()  # command writers whose lifecycle events we follow

    def start_run(self, loaded: LoadedScenario, p: dict[str, Any]) -> None:
        """The state of one run (contract.plant_loop.new_run): plant, command rules, counters."""
        self.mode, self.p, self._run_start = str(p["mode"]), p, time.monotonic()
        self.samples, self.n_samples, self.arbiter, self.loop = report.new_run(loaded, p)
        self.run_cpu = ros.SampleCpu()  # this run's (``cpu``: the process's, said at exit)
        limit = float(p["lockstep_speed_limit"])  # once per run, not per sample
        self._pace_s = (self.samples.sample_time_s / limit
                        if limit > 0 and self.mode == "lockstep" else 0.0)

    def reset_run(self, order: RunOrder) -> None:
        """A persistent run's scenario and settings over the start-up ones (ConfigError)."""
        settings = order.settings(self.get_name())
        self.start_run(self.params.for_run(order.scenario_file, settings),
                       {**self._startup, **{k: v for k, v in settings.items()
                                            if k in report.SETTINGS}})

    def run_one(self, executor: Executor, stopped: Callable[[], bool]
                ) -> tuple[str, RunSummary]:
        """One persistent run (heli_plant_node.runs.RunHost): its outcome and summary."""
        if not self._matched:  # the first run: every endpoint of the graph matched
            ros.wait_for_matches(self, executor, self.matches, self.p["startup_timeout_s"])
            self._matched = True
        self.publishing = True
        outcome = self.run_samples(executor, stopped)
        if outcome != "fault":
            self.publish_diagnostics()  # the run's last status (a fault sent its own)
        self.publishing = False
        return outcome, self.summary

    def publish_diagnostics(self) -> None:
        """The plant's /diagnostics status (in a session, only while a run is on)."""
        if self.publishing:
            status = report.status(self.mode, time.monotonic() - self._run_start, self.loop)
            self.tally.published[g.DIAGNOSTICS] += 1
            ros.publish_unless_shut_down(self, self._diag_pub, ros.diagnostic_status(
                self.samples.stamp_ns(self.loop.plant.step_index), f"{g.PLANT.name}: plant",
                *status))

    def _on_command(self, data: bytes) -> None:
        self.tally.received[g.VOLTAGES] += 1
        if (refused := report.receive_command(self.arbiter, self.samples, data)) is not None:
            ros.log_lines(self, self.loop.once(f"reject-{refused[0]}", refused[1]))
        owner = self.arbiter.owner
        if owner and owner not in self._watched:
            self._watch(owner)

    def _watch(self, writer: str) -> None:
        """Follow a lifecycle writer's transitions: leaving active releases the interface.

        A controller names itself in header.frame_id; a lifecycle one publishes the standard
        ``<name>/transition_event``. One that is not a lifecycle node never does, and hands
        over by falling silent (heli_sil.contract.commands).
        """
        self._watched.add(writer)
        if not NODE_NAME.fullmatch(writer):
            return

        def on_event(event: TransitionEvent) -> None:
            if event.start_state.id == State.PRIMARY_STATE_ACTIVE:
                self.arbiter.release(writer)
        self.create_subscription(TransitionEvent, f"/{writer.lstrip('/')}/transition_event",
                                 on_event, 10)

    def _publish_state(self, k: int) -> None:
        stamp = self.samples.stamp_ns(k)
        self.arbiter.published(k)
        q = self.loop.plant.angles_rad.tolist()  # the state first: it is what the loop waits on
        self._state_pub.publish(self._state_cdr.encode(stamp, q))
        self._clock_pub.publish(cdr.encode_clock(stamp))
        self.tally.published.update((g.JOINT_STATES, g.CLOCK))
        self.loop.schedule.published(k, time.monotonic())
        self.cpu.tick()
        self.run_cpu.tick()
        if self._said_once_published:
            ros.log_lines(self, self._said_once_published, [])
            self._said_once_published = []
        if self.loop.state_published():  # it rests (motors off), or no longer: say so at once
            self.publish_diagnostics()

    def _step(self, k: int) -> bool:
        timed_out = self.loop.timed_out
        going_on, warnings, errors = self.loop.step(k)
        # "the body rests" names the state this step made, which goes out with the next
        # sample; the orchestrator stops the graph when /diagnostics says so (``resting``),
        # so both wait until that state is published (said at once, a stop was seen to land
        # before it, and the bag ended a step above the table)
        resting = [w for w in warnings if g.RESTING_MARK in w]
        self._said_once_published += resting
        ros.log_lines(self, [w for w in warnings if w not in resting], errors)
        if not going_on or self.loop.timed_out != timed_out:
            self.publish_diagnostics()  # an ERROR, a timeout or its end now, not at the tick
        return going_on

    def run(self) -> int:
        """The run, its summary line, the exit code (EXIT_FAULT after a fault); a session's."""
        (executor := ros.make_executor()).add_node(self)
        try:
            if self.session:  # runs on the conductor's orders (heli_sil.contract.run_protocol)
                return PlantRuns(self, self.tally, self).serve(executor)
            ros.wait_for_matches(self, executor, self.matches, self.p["startup_timeout_s"])
            self.run_samples(executor, lambda: not self.context.ok())
            ros.linger(self, executor, float(self.p["linger_s"]))  # readers take the rest
            return EXIT_FAULT if self.loop.fault is not None else 0
        finally:
            executor.remove_node(self)

    def run_samples(self, executor: Executor, stopped: Callable[[], bool]) -> str:
        """Step the run's samples until its end, a fault or ``stopped()``; its outcome."""
        self.get_logger().info(f"graph ready; running {self.n_samples} samples in {self.mode}")
        self._run_start = time.monotonic()
        self._stopped = stopped
        sample = self._lockstep_sample if self.mode == "lockstep" else self._realtime_sample
        pacer = report.Pacer(self.samples.sample_time_s, self._run_start, self.loop.schedule)
        self._not_before = self._run_start  # lockstep_speed_limit: when state k may go out
        outcome = "complete"
        try:
            for k in range(self.n_samples):
                if stopped():  # a stop order: end where it is (the summary follows)
                    raise KeyboardInterrupt
                if not sample(k, executor, pacer):
                    break
        except (KeyboardInterrupt, ExternalShutdownException):  # or SIGINT/SIGTERM mid-sample
            print(f"interrupted at t = {self.loop.plant.time_s:.2f} s", flush=True)
            outcome = "stopped"
        self.summary = report.summary_of(self.loop, time.monotonic() - self._run_start,
                                         self.run_cpu.per_sample_us())
        line = self.summary.line()
        (self.get_logger().info if self.context.ok() else print)(line)  # rosout gone
        ros.publish_unless_shut_down(self, self._summary_pub, String(data=self.summary.to_json()))
        return "fault" if self.loop.fault is not None else outcome

    def _lockstep_sample(self, k: int, executor: Executor, pacer: report.Pacer) -> bool:
        if self._pace_s > 0:  # lockstep_speed_limit; no catching up after a slow sample
            while (remaining := self._not_before - time.monotonic()) > 0 and not self._stopped():
                executor.spin_once(timeout_sec=remaining)
            self._not_before = time.monotonic() + self._pace_s
        self._publish_state(k)
        deadline = time.monotonic() + report.lockstep_patience_s(k, self.arbiter, self.p)
        while (not self.arbiter.has_answer(k) and not self._stopped()
               and (remaining := deadline - time.monotonic()) > 0):
            executor.spin_once(timeout_sec=remaining)
        return True if self._stopped() else self._step(k)  # stopped: the loop ends it

    def _realtime_sample(self, k: int, executor: Executor, pacer: report.Pacer) -> bool:
        if k == 0:  # the clock starts once the loop is closed: state 0 waits as in lockstep
            return self._lockstep_sample(0, executor, pacer) and pacer.restart(time.monotonic())
        slipped, step_at = pacer.publish(k, time.monotonic())
        if slipped:
            ros.log_lines(self, report.overrun_once(self.loop, slipped, self.samples.time_s(k)))
        self._publish_state(k)
        executor.spin_once(timeout_sec=0.0)  # take in what arrived, even when late
        while (remaining := step_at - time.monotonic()) > 0 and self.context.ok():
            executor.spin_once(timeout_sec=remaining)
        return self._step(k)


def main() -> int:
    """Console script ``heli_plant_node``."""
    return ros.run_node(PlantNode, spin=PlantNode.run)  # type: ignore[arg-type]


console = console_script(main)  # the console script heli_plant_node (heli_sil.process)
