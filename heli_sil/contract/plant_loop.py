"""What the plant node reports, computed without rclpy: timing counters, jitter, its status.

The plant node only schedules and does I/O; the command rules are heli_sil.contract.commands,
the physics heli_core.plant. This module turns their counters into the ``/diagnostics``
values and the run's summary (contract.run_summary.RunSummary; one computation of the jitter for
both).
"""

from __future__ import annotations

from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from heli_core.plant import Plant, PlantFault
from heli_core.scenario import LoadedScenario
from heli_core.seeding import rng_streams
from heli_sil.contract import cdr
from heli_sil.contract.commands import (
    NOT_OWNER,
    CommandArbiter,
    CommandCounters,
    Decision,
    Event,
)
from heli_sil.contract.graph import RESTING_MARK, SampleClock
from heli_sil.contract.plant_settings import Mode, PlantSettings
from heli_sil.contract.run_summary import STEADY_FROM, Jitter, RunSummary


def event_texts(decision: Decision, time_s: float, sample_time_s: float) -> list[tuple[str, str]]:
    """(key, log line) of each event of a decision (the node says each once)."""
    out = []
    if Event.TIMEOUT in decision.events:
        out.append(("timeout", f"command timeout: no valid command for "
                    f"{decision.age_samples * sample_time_s:.3f} s at t = {time_s:.2f} s; "
                    "applying 0 V"))
    if Event.RESUMED in decision.events:
        out.append(("resumed", f"commands resumed at t = {time_s:.2f} s"))
    return out


@dataclass
class ScheduleCounters:
    """How the plant's own schedule went (real time), and what it stepped."""

    states: int = 0
    saturated_samples: int = 0  # samples where saturation cut the command
    # real time: between publications; 8 bytes a sample (a list of floats: 32), so a soak of
    # hours stays inside its memory bound
    periods_s: array[float] = field(default_factory=lambda: array("d"))
    overruns: int = 0  # the plant itself fell more than a period behind and slipped
    slipped_s: float = 0.0  # wall time lost to those overruns
    steady: list[float] = field(default_factory=list)  # wall time of states STEADY_FROM, last

    def published(self, k: int, now_s: float) -> None:
        """State k went out at ``now_s`` (wall): counts it, times the steady part of a run."""
        self.states += 1
        if k == STEADY_FROM:
            self.steady = [now_s, now_s]
        elif k > STEADY_FROM and self.steady:
            self.steady[1] = now_s

    def steady_rate(self) -> float | None:
        """Samples per wall second after the start-up (from state STEADY_FROM on)."""
        if len(self.steady) < 2 or self.steady[1] <= self.steady[0]:
            return None
        return (self.states - 1 - STEADY_FROM) / (self.steady[1] - self.steady[0])


class Pacer:
    """The real-time schedule: state k is published at t0 + k T, stepped at t0 + (k + 1) T.

    Falling more than a period behind (descheduled on a busy machine), the schedule slips by
    that much instead of publishing the missed states back to back, which no controller could
    answer; the overruns and the loop periods are counted in ``counters``.
    """

    def __init__(self, period_s: float, start_s: float, counters: ScheduleCounters) -> None:
        self.period_s, self.t0, self.counters = period_s, start_s, counters
        self._previous: float | None = None

    def restart(self, now_s: float) -> bool:
        """State 0 was stepped at ``now_s`` (its answer awaited): state 1 is due now. True."""
        self.t0, self._previous = now_s - self.period_s, now_s
        return True

    def publish(self, k: int, now_s: float) -> tuple[float, float]:
        """Publish state k at ``now_s``: (the slip, 0 when on time; when to step it)."""
        behind = now_s - (self.t0 + k * self.period_s)
        slipped = 0.0
        if behind > self.period_s:
            self.counters.overruns += 1
            self.counters.slipped_s += behind
            self.t0 += behind
            slipped = behind
        if self._previous is not None:
            self.counters.periods_s.append(now_s - self._previous)
        self._previous = now_s
        return slipped, self.t0 + (k + 1) * self.period_s


def jitter_ms(periods_s: Sequence[float], sample_time_s: float) -> np.ndarray:
    """|period - T| in ms of each measured loop period."""
    return np.abs(np.asarray(periods_s, dtype=float) - sample_time_s) * 1e3


def status(mode: str, wall_s: float, loop: SampleLoop) -> tuple[int, str, dict[str, object]]:
    """The plant's /diagnostics status: (0 OK, 1 WARN, 2 ERROR), message, key values."""
    plant, commands = loop.plant, loop.arbiter.counters
    values = status_values(mode, plant.time_s, wall_s, plant.cfg.sample_time_s, commands,
                           loop.schedule, plant.on_lower_stop)
    values["command_timeout"] = str(loop.timed_out).lower()
    values["resting"] = str(loop.resting_out).lower()
    if loop.fault is not None:
        values["fault_time_s"] = f"{loop.fault.time_s:.2f}"
        return 2, f"{loop.fault}; no further states", values
    values["foreign_writers"] = "; ".join(loop.foreign)
    if loop.foreign:  # heli_sil.contract.graph_writers
        return 2, "foreign writers: " + "; ".join(loop.foreign), values
    arbiter = loop.arbiter
    values["command_owner"] = writer_label(arbiter.owner) if arbiter.owner is not None else ""
    if commands.rejected[NOT_OWNER]:
        return 2, (f"two writers on /voltages: {writer_label(arbiter.owner)} holds the command "
                   f"interface, {writer_label(arbiter.intruder)}'s commands are rejected "
                   f"({NOT_OWNER})"), values
    if commands.trouble:
        return 1, "commands missing, late, rejected or timed out", values
    return 0, "ok", values


def status_values(mode: str, simulated_s: float, wall_s: float, sample_time_s: float,
                  commands: CommandCounters, schedule: ScheduleCounters, on_table: bool
                  ) -> dict[str, object]:
    """The plant's /diagnostics key values (docs/graph.md, "Diagnostics")."""
    values: dict[str, object] = {
        "mode": mode, "simulated_time_s": f"{simulated_s:.2f}", "states": schedule.states,
        "commands_applied": commands.commands_applied, "missing": commands.missing,
        "late": commands.late, "timeout_samples": commands.timeout_samples,
        "rejected": sum(commands.rejected.values()),
        **{f"rejected_{k}": v for k, v in sorted(commands.rejected.items())},
        "saturation_time_s": f"{schedule.saturated_samples * sample_time_s:.2f}",
        "real_time_factor": f"{simulated_s / wall_s:.2f}" if wall_s > 0 else "0"}
    if schedule.periods_s:
        recent = jitter_ms(schedule.periods_s[-1000:], sample_time_s)
        values["period_jitter_p99_ms"] = f"{np.percentile(recent, 99):.3f}"
        values["overruns"] = schedule.overruns
        values["slipped_s"] = f"{schedule.slipped_s:.3f}"
    values["on_lower_stop"] = str(on_table).lower()
    return values


def overrun_once(loop: SampleLoop, slipped_s: float, time_s: float) -> list[str]:
    """What the plant says, once a run, when its real-time schedule slipped."""
    return loop.once("overrun", f"the plant fell {slipped_s * 1e3:.0f} ms behind at t = "
                                f"{time_s:.2f} s and slipped its schedule")


def summary_of(loop: SampleLoop, wall_s: float, cpu_us_per_sample: float | None = None
               ) -> RunSummary:
    """The summary of the run ``loop`` stepped in ``wall_s`` (its CPU per sample, if known)."""
    c, schedule, fault = loop.arbiter.counters, loop.schedule, loop.fault
    jitter = None
    if schedule.periods_s:
        j = jitter_ms(schedule.periods_s, loop.plant.cfg.sample_time_s)
        jitter = Jitter(float(np.percentile(j, 50)), float(np.percentile(j, 99)),
                        float(j.max()), schedule.overruns, float(schedule.slipped_s))
    return RunSummary(
        states=schedule.states, commands_applied=c.commands_applied, missing=c.missing,
        late=c.late, timeout_samples=c.timeout_samples, rejected=dict(c.rejected),
        simulated_s=float(loop.plant.time_s), wall_s=float(wall_s),
        steady_rate=schedule.steady_rate(), jitter=jitter,
        fault=None if fault is None else str(fault),
        fault_time_s=None if fault is None else float(fault.time_s),
        cpu_us_per_sample=cpu_us_per_sample, foreign_writers=list(loop.foreign_seen))


def new_run(loaded: LoadedScenario, settings: PlantSettings
            ) -> tuple[SampleClock, int, CommandArbiter, SampleLoop]:
    """One run's state from its scenario and the plant's settings.

    Its clock, its number of samples, the command rules and the sample loop with a new
    Plant whose disturbance stream comes from the scenario's seed: the same state a freshly
    started plant node has (a session's reset builds it again).
    """
    s = loaded.scenario
    plant = Plant(loaded.plant_config(), np.deg2rad(s.initial_posture_deg),
                  rng_streams(s.seed)[0])
    arbiter = CommandArbiter(settings.command_timeout_s / s.sample_time_s,
                             realtime=settings.mode is Mode.REALTIME)
    loop = SampleLoop(plant, arbiter, ScheduleCounters(), settings.nonfinite_state_at_s)
    return SampleClock(s.sample_time_s), s.n_samples, arbiter, loop


def lockstep_patience_s(k: int, arbiter: CommandArbiter, settings: PlantSettings) -> float:
    """Lockstep: how long state k waits for its answer (wall s).

    The first state waits as long as the start-up may take; then ``lockstep_wait_s``, and
    1/20 of it after a sample went unanswered (a silent controller does not stall the run).
    """
    wait = settings.lockstep_wait_s
    if k == 0:
        return settings.startup_timeout_s
    return wait if arbiter.last_answered == k - 1 else wait / 20.0


def receive_command(arbiter: CommandArbiter, samples: SampleClock, data: bytes
                    ) -> tuple[str, str] | None:
    """Hand a /voltages message's CDR to the rules: None, or (reason, what to log once)."""
    try:
        msg = cdr.decode_joint_state(data)
    except cdr.CdrError as err:
        arbiter.malformed()
        return "malformed", f"rejected a command (malformed: {err}); not applied"
    owner = arbiter.owner
    ok, reason = arbiter.receive(samples.index(msg.stamp_ns), list(msg.name), list(msg.effort),
                                 writer=msg.frame_id)
    if ok:
        return None
    if reason == NOT_OWNER:
        return reason, (f"rejected commands from {writer_label(msg.frame_id)} ({NOT_OWNER}): "
                        f"{writer_label(owner)} holds the command interface; one controller "
                        "at a time (deactivate one, or use heli-sil swap)")
    return reason, (f"rejected a command ({reason}): names {list(msg.name)}, effort "
                    f"{list(msg.effort)}; not applied")


def writer_label(writer: str | None) -> str:
    """How the plant names a /voltages writer (its header.frame_id)."""
    return writer or "a writer without a frame_id"


class Once:
    """Say each thing once until it is reset (timeout and resume alternate, landings repeat)."""

    def __init__(self) -> None:
        self._said: set[str] = set()

    def __call__(self, key: str, text: str) -> list[str]:
        """[text] the first time for ``key``, [] afterwards."""
        if key in self._said:
            return []
        self._said.add(key)
        return [text]

    def reset(self, key: str) -> None:
        """Say ``key`` again next time."""
        self._said.discard(key)


class SampleLoop:
    """One plant sample without I/O: the command rules, the step, what to log (once each).

    ``fault_at_s`` >= 0 injects a fault: the state is corrupted with NaN at that time, and the
    plant's own check stops it (the fault tests). After a PlantFault, ``fault`` holds it.
    ``timed_out``: the last step applied 0 V after the command timeout. ``resting_out``: the
    state that went out last (``state_published``) rests on the lower stop with the motors
    off, the safe state the orchestrator waits for after a death (``/diagnostics`` key
    ``resting``).
    """

    def __init__(self, plant: Plant, arbiter: CommandArbiter, schedule: ScheduleCounters,
                 fault_at_s: float) -> None:
        self.plant, self.arbiter, self.schedule = plant, arbiter, schedule
        self.fault_at_s = fault_at_s
        self.fault: PlantFault | None = None
        self.once = Once()
        self.timed_out = False
        self.foreign: list[str] = []  # writers on the graph's topics that are not its own, now
        self.foreign_seen: list[str] = []  # every one this run (the summary's)
        self._resting = False  # the state the last step made rests, motors off
        self.resting_out = False

    def state_published(self) -> bool:
        """The state the last step made went out: True when ``resting_out`` changed."""
        changed = self._resting != self.resting_out
        self.resting_out = self._resting
        return changed

    def step(self, k: int) -> tuple[bool, list[str], list[str]]:
        """Apply sample k's command: (the plant goes on, warnings, errors) to log."""
        d = self.arbiter.decide(k)
        warnings: list[str] = []
        for key, text in event_texts(d, k * self.plant.cfg.sample_time_s,
                                     self.plant.cfg.sample_time_s):
            self.once.reset({"timeout": "resumed", "resumed": "timeout"}[key])
            warnings += self.once(key, text)
        if 0.0 <= self.fault_at_s <= self.plant.time_s:
            self.fault_at_s = -1.0
            self.plant.x = np.full_like(self.plant.x, np.nan)  # the injected fault
        try:
            applied = self.plant.step(d.volts)
        except PlantFault as err:
            self.fault = err
            return False, warnings, self.once("fault", f"{err}; the plant stops: no further "
                                              "states are published")
        self.schedule.saturated_samples += int(np.any(applied != d.volts))
        self.timed_out = d.timed_out
        self._resting = self.plant.on_lower_stop and d.timed_out
        if not self.plant.on_lower_stop:
            self.once.reset("resting")  # airborne again: say the next landing
        elif d.timed_out:
            warnings += self.once("resting", f"motors off: {RESTING_MARK} at t = "
                                  f"{self.plant.time_s:.2f} s")
        return True, warnings, []
