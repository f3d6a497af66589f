"""PlantNode: owns simulated time, publishes /clock and /joint_states, applies /voltages.

Scheduling and I/O only (docs/graph.md): the physics is heli_core.plant; the command rules, one
sample's step, the pacing and the reports are pure code in heli_sil.contract. ``lockstep`` steps
state k once its answer came (or after ``lockstep_wait_s``, 1/20 of it once a sample went
unanswered); ``realtime`` runs at 100 Hz. A PlantFault stops the plant: exit code 3.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import Executor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from heli_core.plant import Plant
from heli_core.seeding import rng_streams
from heli_sil.contract import cdr
from heli_sil.contract import graph as g
from heli_sil.contract import plant as report
from heli_sil.contract.commands import CommandArbiter
from heli_sil.ros import common as ros
from heli_sil.ros.params import ScenarioParameters

EXIT_FAULT = 3  # the plant stopped on a PlantFault


class PlantNode(Node):
    """The helicopter as a node."""

    def __init__(self) -> None:
        super().__init__(g.PLANT.name)
        self._params = ScenarioParameters(self, g.PLANT.parameters, read_only=g.PLANT.read_only)
        p = {name: self.declare_parameter(name, default, ParameterDescriptor(
            description=text, read_only=True)).value
            for name, (default, text) in report.SETTINGS.items()}
        report.check_settings(p)
        self.mode, self.p = str(p["mode"]), p
        s = self._params.loaded.scenario
        self.samples, self.n_samples = g.SampleClock(s.sample_time_s), s.n_samples
        plant = Plant(self._params.loaded.plant_config(), np.deg2rad(s.initial_posture_deg),
                      rng_streams(s.seed)[0])
        self.arbiter = CommandArbiter(p["command_timeout_s"] / s.sample_time_s,
                                      realtime=self.mode == "realtime")
        self.loop = report.SampleLoop(plant, self.arbiter, report.ScheduleCounters(),
                                      float(p["fault_injection.nonfinite_state_at_s"]))
        self._run_start, self.cpu, qos = time.monotonic(), ros.SampleCpu(), ros.graph_qos()
        self._diag_pub = self.create_publisher(DiagnosticArray, g.DIAGNOSTICS, qos)
        self.create_timer(ros.DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._clock_pub = self.create_publisher(Clock, g.CLOCK, qos)
        self._state_pub = self.create_publisher(JointState, g.JOINT_STATES, qos)
        self._state_cdr = cdr.JointStateEncoder(g.JOINT_NAMES, "position")
        self._command_sub = self.create_subscription(JointState, g.VOLTAGES, self._on_command, qos,
                                                     raw=True)  # CDR in and out: contract.cdr
        self._matches = {"/joint_states": (self._state_pub, ros.declare_min_subscribers(self)),
                         "/clock": (self._clock_pub, int(p["min_clock_subscribers"])),
                         "/voltages": (self._command_sub, int(p["min_command_publishers"]))}

    def _log(self, warnings: list[str], errors: tuple[str, ...] | list[str] = ()) -> None:
        for text in warnings:
            self.get_logger().warn(text)
        for text in errors:
            self.get_logger().error(text)

    def _publish_diagnostics(self) -> None:
        level, message, values = report.status(self.mode, time.monotonic() - self._run_start,
                                               self.loop)
        ros.publish_unless_shut_down(self, self._diag_pub, ros.diagnostic_status(
            self.samples.stamp_ns(self.loop.plant.step_index), f"{g.PLANT.name}: plant", level,
            message, values))

    def _on_command(self, data: bytes) -> None:
        refused = report.receive_command(self.arbiter, self.samples, data)
        if refused is not None:
            self._log(self.loop.once(f"reject-{refused[0]}", refused[1]))

    def _publish_state(self, k: int) -> None:
        stamp = self.samples.stamp_ns(k)
        self.arbiter.published(k)
        q = self.loop.plant.angles_rad.tolist()  # the state first: it is what the loop waits on
        self._state_pub.publish(self._state_cdr.encode(stamp, q))
        self._clock_pub.publish(cdr.encode_clock(stamp))
        self.loop.schedule.published(k, time.monotonic())
        self.cpu.tick()

    def _step(self, k: int) -> bool:
        going_on, warnings, errors = self.loop.step(k)
        self._log(warnings, errors)
        if not going_on:
            self._publish_diagnostics()  # the ERROR status now, not at the next tick
        return going_on

    def run(self) -> int:
        """The whole run, then a summary line; the exit code (EXIT_FAULT after a fault)."""
        executor = ros.make_executor()
        executor.add_node(self)
        ros.wait_for_matches(self, executor, self._matches, float(self.p["startup_timeout_s"]))
        self.get_logger().info(f"graph ready; running {self.n_samples} samples in {self.mode}")
        self._run_start = time.monotonic()
        sample = self._lockstep_sample if self.mode == "lockstep" else self._realtime_sample
        pacer = report.Pacer(self.samples.sample_time_s, self._run_start, self.loop.schedule)
        for k in range(self.n_samples):
            if not self.context.ok():  # SIGINT: end where it is (the summary follows)
                print(f"interrupted at t = {self.samples.time_s(k):.2f} s", flush=True)
                break
            if not sample(k, executor, pacer):
                break
        fault = self.loop.fault
        self.get_logger().info(report.summary_line(
            self.loop.plant.time_s, time.monotonic() - self._run_start,
            self.samples.sample_time_s, self.arbiter.counters, self.loop.schedule,
            None if fault is None else fault.time_s))
        executor.remove_node(self)
        return EXIT_FAULT if fault is not None else 0

    def _lockstep_sample(self, k: int, executor: Executor, pacer: report.Pacer) -> bool:
        self._publish_state(k)
        wait = float(self.p["lockstep_wait_s"])
        patience = (float(self.p["startup_timeout_s"]) if k == 0 else wait
                    if self.arbiter.last_answered == k - 1 else wait / 20.0)
        deadline = time.monotonic() + patience
        while not self.arbiter.has_answer(k) and self.context.ok():
            if (remaining := deadline - time.monotonic()) <= 0:
                break
            executor.spin_once(timeout_sec=remaining)
        return self._step(k)

    def _realtime_sample(self, k: int, executor: Executor, pacer: report.Pacer) -> bool:
        slipped, step_at = pacer.publish(k, time.monotonic())
        if slipped:
            self._log(self.loop.once("overrun", f"the plant fell {slipped * 1e3:.0f} ms behind "
                                     f"at t = {self.samples.time_s(k):.2f} s and slipped its "
                                     "schedule"))
        self._publish_state(k)
        executor.spin_once(timeout_sec=0.0)  # take in what arrived, even when late
        while (remaining := step_at - time.monotonic()) > 0 and self.context.ok():
            executor.spin_once(timeout_sec=remaining)
        return self._step(k)


def main() -> int:
    """Console script ``heli_plant_node``."""
    return ros.run_node(PlantNode, spin=lambda node: node.run() if isinstance(node, PlantNode)
                        else None)
