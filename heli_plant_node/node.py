"""PlantNode: owns simulated time, publishes /clock and /joint_states, applies /voltages.

Modes (parameter ``mode``):
- ``lockstep``: sample k is integrated only after the command answering state k arrived (or
  ``lockstep_wait_s`` of wall time passed: the sample is counted missing and the last command
  is held; after a miss the wait shrinks twentyfold until commands resume, since the
  controller is evidently gone). The answer to state 0 may take up to ``startup_timeout_s``:
  the graph is ready when its first sample is answered. Deterministic, as fast as the graph
  allows.
- ``realtime``: a 100 Hz wall-clock loop applies the latest command; commands that do not
  answer the previous state in time are counted late, missing ones missing. When the plant
  itself falls more than a period behind (descheduled on a busy machine, or a swap's service
  calls), it slips its schedule instead of publishing the missed states back to back, which
  would leave the controller no time to answer any of them; overruns are counted.
Safety: when the newest valid command answers a state more than ``command_timeout_s`` older
than the current one (in the plant's samples: simulated time, which in real time follows the
wall clock) the plant applies 0 V and says so once; the body-heavy rig then falls onto its
table, and the plant says once when it rests there (the orchestrator waits for that line
before it stops a graph whose controller died). Commands with wrong names, wrong length or
non-finite values are rejected and counted, never applied; saturation always holds.
Fault: a step that would give a non-finite state or one beyond the stops (heli_core.plant.
PlantFault) stops the plant: an error log, an ERROR status on /diagnostics, no further state,
exit code 3. ``fault_injection.nonfinite_state_at_s`` makes one on purpose (fault tests).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import Executor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from heli_core.config import ConfigError
from heli_core.plant import Plant, PlantFault
from heli_core.seeding import rng_streams
from heli_sil.graph import (
    CLOCK,
    DIAGNOSTICS,
    JOINT_NAMES,
    JOINT_STATES,
    NODE_PARAMETERS,
    NODE_READ_ONLY,
    RESTING_MARK,
    VOLTAGES,
    SampleClock,
    parse_command,
)
from heli_sil.ros_common import (
    DIAGNOSTICS_PERIOD_S,
    declare_min_subscribers,
    diagnostic_array,
    graph_qos,
    joint_state,
    make_executor,
    publish_unless_shut_down,
    run_node,
    stamp_ns,
    to_time,
)
from heli_sil.ros_params import ScenarioParameters


@dataclass
class PlantCounters:
    """What the plant counts during a run."""

    states: int = 0
    commands_applied: int = 0
    missing: int = 0
    late: int = 0
    timeout_samples: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    periods_s: list[float] = field(default_factory=list)
    overruns: int = 0  # realtime: the plant itself fell more than a period behind and slipped
    slipped_s: float = 0.0  # realtime: wall time lost to those overruns
    saturated_samples: int = 0  # samples where saturation cut the command


EXIT_FAULT = 3  # the plant stopped on a PlantFault


class PlantNode(Node):
    """The helicopter as a node."""

    def __init__(self) -> None:
        super().__init__("heli_plant")
        self._params = ScenarioParameters(self, NODE_PARAMETERS["heli_plant"],
                                          read_only=NODE_READ_ONLY["heli_plant"])
        self.mode = self._declare("mode", "lockstep", "lockstep or realtime")
        if self.mode not in ("lockstep", "realtime"):
            raise ConfigError(f"mode must be 'lockstep' or 'realtime', got {self.mode!r}")
        self.command_timeout_s = float(self._declare(
            "command_timeout_s", 0.05, "the newest valid command answers a state this much "
            "older than the current one: apply 0 V (simulated time; in realtime it follows "
            "the wall clock) [unit: s]"))
        self.lockstep_wait_s = float(self._declare(
            "lockstep_wait_s", 1.0, "lockstep: wall time to wait for the command answering a "
            "state before the sample counts as missing [unit: s]"))
        self.startup_timeout_s = float(self._declare(
            "startup_timeout_s", 30.0, "bound on waiting for the graph [unit: s]"))
        self.min_subscribers = declare_min_subscribers(self)
        # /clock has other readers than /joint_states (the reference, not the controllers)
        self.min_clock_subscribers = int(self._declare(
            "min_clock_subscribers", 1, "matched /clock subscriptions to wait for at start "
            "(min_subscribers counts those of /joint_states)"))
        self.swap_at_s = float(self._declare(
            "swap_at_s", -1.0, "swap controllers before the first state at or after this "
            "simulated time (negative: no swap) [unit: s]"))
        self.swap_to = str(self._declare("swap_to", "", "controller node to activate"))
        self.swap_from = str(self._declare("swap_from", "", "controller node to deactivate"))
        self._swapped = False
        self.min_command_publishers = int(self._declare(
            "min_command_publishers", 1, "matched /voltages publishers to wait for at start"))
        self.fault_at_s = float(self._declare(
            "fault_injection.nonfinite_state_at_s", -1.0, "fault injection (tests of the fault "
            "path): corrupt the state with NaN at this simulated time; negative: never "
            "[unit: s]"))
        self.fault: PlantFault | None = None
        for name, value in (("command_timeout_s", self.command_timeout_s),
                            ("lockstep_wait_s", self.lockstep_wait_s),
                            ("startup_timeout_s", self.startup_timeout_s)):
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"{name} must be a finite number > 0, got {value}")
        loaded = self._params.loaded
        s = loaded.scenario
        self.samples = SampleClock(s.sample_time_s)
        self.n_samples = s.n_samples
        plant_rng, _ = rng_streams(s.seed)
        self.plant = Plant(loaded.plant_config(), np.deg2rad(s.initial_posture_deg), plant_rng)
        self.counters = PlantCounters()
        self._commands: dict[int, tuple[float, float]] = {}
        self._latest: tuple[int, tuple[float, float]] | None = None  # newest answer (k, volts)
        self._warned: set[str] = set()
        self._deadline_passed = -1  # realtime: last sample whose command deadline has passed
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, graph_qos())
        self._run_start = time.monotonic()
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._clock_pub = self.create_publisher(Clock, CLOCK, graph_qos())
        self._state_pub = self.create_publisher(JointState, JOINT_STATES, graph_qos())
        self._command_sub = self.create_subscription(JointState, VOLTAGES, self._on_command,
                                                     graph_qos())

    def _declare(self, name: str, default: object, text: str) -> object:
        return self.declare_parameter(name, default, ParameterDescriptor(
            description=text, read_only=True)).value

    def _publish_diagnostics(self) -> None:
        c = self.counters
        sim_s = self.plant.time_s
        wall_s = time.monotonic() - self._run_start
        values: dict[str, object] = {
            "mode": self.mode, "simulated_time_s": f"{sim_s:.2f}", "states": c.states,
            "commands_applied": c.commands_applied, "missing": c.missing, "late": c.late,
            "timeout_samples": c.timeout_samples,
            "rejected": sum(c.rejected.values()), **{f"rejected_{k}": v
                                                     for k, v in sorted(c.rejected.items())},
            "saturation_time_s": f"{c.saturated_samples * self.samples.sample_time_s:.2f}",
            "real_time_factor": f"{sim_s / wall_s:.2f}" if wall_s > 0 else "0"}
        if c.periods_s:
            jitter_ms = np.abs(np.asarray(c.periods_s[-1000:]) - self.samples.sample_time_s) * 1e3
            values["period_jitter_p99_ms"] = f"{np.percentile(jitter_ms, 99):.3f}"
            values["overruns"] = c.overruns
            values["slipped_s"] = f"{c.slipped_s:.3f}"
        values["on_lower_stop"] = str(self._on_table()).lower()
        trouble = c.missing + c.late + c.timeout_samples + sum(c.rejected.values())
        message = ("commands missing, late, rejected or timed out" if trouble else "ok")
        if self.fault is not None:
            message = f"{self.fault}; no further states"
            values["fault_time_s"] = f"{self.fault.time_s:.2f}"
        publish_unless_shut_down(self, self._diag_pub, diagnostic_array(
            self.samples.stamp_ns(self.plant.step_index), "heli_plant: plant", trouble > 0,
            message, values, error=self.fault is not None))

    def _on_table(self) -> bool:
        """On the lower elevation stop and at rest there."""
        lower = self.plant.cfg.stops.lower_rad[0]
        return bool(self.plant.x[0] == lower and self.plant.x[3] == 0.0)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warn(text)

    def _on_command(self, msg: JointState) -> None:
        volts, reason = parse_command(list(msg.name), list(msg.effort))
        if volts is None:
            self.counters.rejected[reason] += 1
            self._warn_once(f"reject-{reason}", f"rejected a command ({reason}): names "
                            f"{list(msg.name)}, effort {list(msg.effort)}; not applied")
            return
        k = self.samples.index(stamp_ns(msg.header.stamp))
        if k <= self._deadline_passed:
            self.counters.late += 1  # realtime: arrived after the sample it answers was stepped
        self._commands[k] = volts
        if self._latest is None or k >= self._latest[0]:
            self._latest = (k, volts)

    def _maybe_swap(self, k: int, executor: Executor) -> None:
        """The scheduled swap, at a sample boundary: deterministic in lockstep."""
        if self._swapped or self.swap_at_s < 0 or self.samples.time_s(k) < self.swap_at_s - 1e-9:
            return
        from heli_sil.swap import SwapError, swap
        self._swapped = True

        class _Session:
            node = self

            @staticmethod
            def wait(future: Any, timeout_s: float) -> Any:
                end = time.monotonic() + timeout_s
                while (future is None or not future.done()) and time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.01)
                return future.result() if future is not None and future.done() else None

        try:
            done = swap(_Session(), self.swap_to, self.swap_from or None)
            self.get_logger().info(f"swapped {done} at t = {self.samples.time_s(k):.2f} s")
        except SwapError as err:
            self.get_logger().error(f"swap at t = {self.samples.time_s(k):.2f} s failed: {err}")

    def _publish_state(self, k: int) -> None:
        stamp = to_time(self.samples.stamp_ns(k))
        self._clock_pub.publish(Clock(clock=stamp))
        msg = joint_state(self.samples.stamp_ns(k), JOINT_NAMES, position=self.plant.angles_rad)
        self._state_pub.publish(msg)
        self.counters.states += 1

    def wait_for_graph(self, executor: Executor) -> None:
        """Block until the plant's own endpoints are matched (bounded by startup_timeout_s).

        /joint_states needs ``min_subscribers`` matched subscriptions, /clock
        ``min_clock_subscribers`` and /voltages ``min_command_publishers`` matched
        publishers; the other nodes hold their own first messages until their subscribers
        are matched (MatchedPublisher), so no sample is lost at the start.
        """
        deadline = time.monotonic() + self.startup_timeout_s
        while True:
            missing = {name: (have, want) for name, have, want in (
                ("/joint_states subscribers", self._state_pub.get_subscription_count(),
                 self.min_subscribers),
                ("/clock subscribers", self._clock_pub.get_subscription_count(),
                 self.min_clock_subscribers),
                ("/voltages publishers", self._command_sub.get_publisher_count(),
                 self.min_command_publishers))
                if have < want}
            if not missing:
                break
            if time.monotonic() > deadline:
                raise ConfigError(f"graph not ready after {self.startup_timeout_s} s; "
                                  f"matched (have, want): {missing}")
            executor.spin_once(timeout_sec=0.02)
        self.get_logger().info(f"graph ready; running {self.n_samples} samples in {self.mode}")

    def _command_for(self, k: int, last: tuple[int, tuple[float, float]] | None,
                     age_s: float) -> np.ndarray:
        """Command to apply at sample k given the last valid one and its age."""
        if last is None or age_s > self.command_timeout_s:
            self.counters.timeout_samples += 1
            self._warn_once("timeout", f"command timeout: no valid command for "
                            f"{age_s:.3f} s at t = {self.samples.time_s(k):.2f} s; applying 0 V")
            self._warned.discard("resumed")
            return np.zeros(2)
        if "timeout" in self._warned:
            self._warned.discard("timeout")
            self._warn_once("resumed", f"commands resumed at t = {self.samples.time_s(k):.2f} s")
        self.counters.commands_applied += 1
        return np.asarray(last[1])

    def _interrupted(self, k: int) -> bool:
        """SIGINT shuts the context down: end the run where it is (the summary follows)."""
        if self.context.ok():
            return False
        print(f"interrupted at t = {self.samples.time_s(k):.2f} s", flush=True)
        return True

    def _step(self, command: np.ndarray) -> bool:
        """Step the plant; False (and the fault reported) when it cannot."""
        if 0.0 <= self.fault_at_s <= self.plant.time_s:
            self.fault_at_s = -1.0
            self.plant.x = np.full_like(self.plant.x, np.nan)  # the injected fault
        try:
            applied = self.plant.step(command)
        except PlantFault as err:
            self.fault = err
            self.get_logger().error(f"{err}; the plant stops: no further states are published")
            self._publish_diagnostics()
            return False
        if np.any(applied != command):
            self.counters.saturated_samples += 1
        timed_out = "timeout" in self._warned
        if timed_out and self._on_table():
            self._warn_once("resting", f"motors off: {RESTING_MARK} at t = "
                            f"{self.plant.time_s:.2f} s")
        elif not self._on_table():
            self._warned.discard("resting")
        return True

    def run(self) -> int:
        """The whole run, then a summary line; the exit code (EXIT_FAULT after a fault)."""
        executor = make_executor()
        executor.add_node(self)
        self.wait_for_graph(executor)
        start = self._run_start = time.monotonic()
        if self.mode == "lockstep":
            self._run_lockstep(executor)
        else:
            self._run_realtime(executor)
        wall = time.monotonic() - start
        c = self.counters
        sim = self.plant.time_s  # the whole run, or up to an interruption
        text = (f"done: {c.states} states, {c.commands_applied} commands applied, "
                f"{c.missing} missing, {c.late} late, {c.timeout_samples} samples at 0 V "
                f"(timeout), rejected {dict(c.rejected) or 0}; {sim:.2f} s simulated in "
                f"{wall:.2f} s wall ({sim / wall:.1f}x real time)")
        if c.periods_s:
            jitter_ms = np.abs(np.asarray(c.periods_s) - self.samples.sample_time_s) * 1e3
            text += (f"; loop period jitter p50 {np.percentile(jitter_ms, 50):.3f} ms, "
                     f"p99 {np.percentile(jitter_ms, 99):.3f} ms, max {jitter_ms.max():.3f} ms"
                     f"; {c.overruns} overruns ({c.slipped_s:.3f} s slipped)")
        if self.fault is not None:
            text += f"; stopped by a fault at t = {self.fault.time_s:.2f} s"
        self.get_logger().info(text)
        executor.remove_node(self)
        return EXIT_FAULT if self.fault is not None else 0

    def _run_lockstep(self, executor: Executor) -> None:
        last: tuple[int, tuple[float, float]] | None = None
        for k in range(self.n_samples):
            if self._interrupted(k):
                return
            self._maybe_swap(k, executor)
            self._publish_state(k)
            if k == 0:
                patience = self.startup_timeout_s  # first answer: the graph's warm-up
            elif last is not None and last[0] == k - 1:
                patience = self.lockstep_wait_s
            else:
                patience = self.lockstep_wait_s / 20.0
            deadline = time.monotonic() + patience
            while k not in self._commands and self.context.ok():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                executor.spin_once(timeout_sec=remaining)
            volts = self._commands.pop(k, None)
            for old in [j for j in self._commands if j < k]:
                del self._commands[old]
            if volts is None:
                self.counters.missing += 1
            else:
                last = (k, volts)
            age = (k - last[0]) * self.samples.sample_time_s if last is not None else np.inf
            if not self._step(self._command_for(k, last, age)):
                return

    def _run_realtime(self, executor: Executor) -> None:
        period = self.samples.sample_time_s
        t0 = time.monotonic()
        previous_publish = None
        for k in range(self.n_samples):
            if self._interrupted(k):
                return
            self._maybe_swap(k, executor)
            now = time.monotonic()
            behind_s = now - (t0 + k * period)
            if behind_s > period:
                # Slip rather than catch up: states published back to back could not be
                # answered, and a 0.1 s stall would become 0.3 s of missing commands.
                self.counters.overruns += 1
                self.counters.slipped_s += behind_s
                t0 += behind_s
                self._warn_once("overrun", f"the plant fell {behind_s * 1e3:.0f} ms behind "
                                f"at t = {self.samples.time_s(k):.2f} s and slipped its "
                                "schedule (overruns are counted in /diagnostics)")
            if previous_publish is not None:
                self.counters.periods_s.append(now - previous_publish)
            previous_publish = now
            self._publish_state(k)
            step_at = t0 + (k + 1) * period
            executor.spin_once(timeout_sec=0.0)  # take in what arrived, even when late
            while (remaining := step_at - time.monotonic()) > 0 and self.context.ok():
                executor.spin_once(timeout_sec=remaining)
            latest = self._latest
            if latest is None or latest[0] < k:
                self.counters.missing += 1  # nothing answered state k before its deadline
            self._deadline_passed = k
            self._commands.clear()
            age = (k - latest[0]) * period if latest is not None else np.inf
            if not self._step(self._command_for(k, latest, age)):
                return


def main() -> int:
    """Console script ``heli_plant_node``."""
    return run_node(PlantNode, spin=lambda node: node.run() if isinstance(node, PlantNode)
                    else None)
