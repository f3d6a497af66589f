"""When the plant's states go out and step, and what it says when, decided without rclpy.

One run's schedule (``PlantSchedule``) over its sample loop (heli_sil.contract.plant_loop): in
lockstep, when state k may go out under ``lockstep_speed_limit`` and how long it waits for
its answer (``lockstep_patience_s``); in realtime, when it goes out and steps (``Pacer``);
what a sample says at once and what waits for the next published state; when the
``/diagnostics`` status goes out at once instead of at the timer's tick. The plant node does
the I/O; heli_plant_node.schedule waits, with the executor, for what this decides.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from heli_sil.contract.graph import RESTING_MARK, SampleClock
from heli_sil.contract.plant_loop import Pacer, SampleLoop, lockstep_patience_s, overrun_once
from heli_sil.contract.plant_settings import PlantSettings


@dataclass(frozen=True)
class Said:
    """What the node logs now, and whether its status goes out now (not at the tick).

    ``going_on``: after a step, False when the plant stopped (a fault).
    """

    warnings: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    report: bool = False
    going_on: bool = True


class PlantSchedule:
    """One run's schedule: the node asks it before and after each state it publishes.

    ``settings``: the plant's (contract.plant_settings).
    Times are wall times (monotonic, s); ``start`` sets where the run's samples begin.
    """

    def __init__(self, loop: SampleLoop, samples: SampleClock, settings: PlantSettings) -> None:
        self.loop, self.samples, self.settings = loop, samples, settings
        self.lockstep = settings.lockstep
        limit = settings.lockstep_speed_limit  # once per run, not per sample
        self.pace_s = samples.sample_time_s / limit if limit > 0 and self.lockstep else 0.0
        # "the body rests" names the state the step made, which goes out with the next
        # sample; the orchestrator stops the graph when /diagnostics says so (``resting``),
        # so both wait until that state is published (said at once, a stop was seen to land
        # before it, and the bag ended a step above the table)
        self._held: list[str] = []
        self.start(0.0)

    def start(self, now_s: float) -> None:
        """The run's samples start at ``now_s``: state 0 may go out at once."""
        self.pacer = Pacer(self.samples.sample_time_s, now_s, self.loop.schedule)
        self._not_before = now_s

    def send_at(self) -> float:
        """Lockstep: when the next state may go out under the speed limit."""
        return self._not_before

    def sending(self, now_s: float) -> None:
        """A state goes out at ``now_s``: the next one ``pace_s`` later (no catching up)."""
        if self.pace_s > 0:
            self._not_before = now_s + self.pace_s

    def going_out(self, k: int) -> int:
        """State k is about to be published (the command rules know it): its stamp (ns)."""
        self.loop.arbiter.published(k)
        return self.samples.stamp_ns(k)

    def published(self, k: int, now_s: float) -> Said:
        """State k went out at ``now_s``: the lines held for it; the status at once on a rest.

        ``report``: whether the published state rests (motors off) changed, either way.
        """
        self.loop.schedule.published(k, now_s)
        held, self._held = self._held, []
        return Said(warnings=held, report=self.loop.state_published())

    def answer_by(self, k: int, now_s: float) -> float:
        """Lockstep: until when state k, published at ``now_s``, waits for its answer."""
        return now_s + lockstep_patience_s(k, self.loop.arbiter, self.settings)

    def answered(self, k: int) -> bool:
        """State k has its answer."""
        return self.loop.arbiter.has_answer(k)

    def closed(self, now_s: float) -> bool:
        """Realtime: state 0 was answered and stepped at ``now_s``; the clock starts. True."""
        return self.pacer.restart(now_s)

    def due(self, k: int, now_s: float) -> tuple[float, list[str]]:
        """Realtime: state k goes out at ``now_s``: (when to step it, an overrun to say)."""
        slipped, step_at = self.pacer.publish(k, now_s)
        if not slipped:
            return step_at, []
        return step_at, overrun_once(self.loop, slipped, self.samples.time_s(k))

    def step(self, k: int) -> Said:
        """Step sample k: what to say now (a rest waits for its state, ``published``).

        ``report``: the status goes out at once, on an ERROR, a timeout or its end.
        """
        timed_out = self.loop.timed_out
        going_on, warnings, errors = self.loop.step(k)
        resting = [w for w in warnings if RESTING_MARK in w]
        self._held += resting
        return Said([w for w in warnings if w not in resting], errors,
                    not going_on or self.loop.timed_out != timed_out, going_on)
