"""The plant's run of samples, driven by the executor: it waits for what the schedule decides.

``lockstep``: state k steps once answered (or after ``lockstep_wait_s``, 1/20 of it after an
unanswered one, or a stop), under ``lockstep_speed_limit``; ``realtime``: 100 Hz from the
first answer on. The decisions are heli_sil.contract.plant_schedule's; the node publishes
and logs through the callables it hands over: this module never reads the node's fields.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rclpy.executors import Executor, ExternalShutdownException

from heli_sil.contract.plant_schedule import PlantSchedule, Said
from heli_sil.contract.run_protocol import Outcome


class SampleDriver:
    """Steps one run's samples: ``publish(k)`` sends state k (what it returns is said)."""

    def __init__(self, executor: Executor, schedule: PlantSchedule,
                 publish: Callable[[int], Said], say: Callable[[Said], None],
                 stopped: Callable[[], bool], ok: Callable[[], bool]) -> None:
        self._executor, self._schedule = executor, schedule
        self._publish, self._say, self._stopped, self._ok = publish, say, stopped, ok

    def run(self, n_samples: int) -> Outcome:
        """Samples 0 .. n_samples - 1 until a fault or a stop: COMPLETE or STOPPED."""
        sample = self._lockstep if self._schedule.lockstep else self._realtime
        try:
            for k in range(n_samples):
                if self._stopped():  # a stop order: end where it is (the summary follows)
                    raise KeyboardInterrupt
                if not sample(k):
                    break
        except (KeyboardInterrupt, ExternalShutdownException):  # or SIGINT/SIGTERM mid-sample
            return Outcome.STOPPED
        return Outcome.COMPLETE

    def _spin_until(self, done: Callable[[], bool], until_s: float) -> None:
        while not done() and (remaining := until_s - time.monotonic()) > 0:
            self._executor.spin_once(timeout_sec=remaining)

    def _lockstep(self, k: int) -> bool:
        s = self._schedule
        if s.pace_s > 0:  # lockstep_speed_limit
            self._spin_until(self._stopped, s.send_at())
            s.sending(time.monotonic())
        self._say(self._publish(k))
        self._spin_until(lambda: s.answered(k) or self._stopped(),
                         s.answer_by(k, time.monotonic()))
        return True if self._stopped() else self._step(k)  # stopped: the loop ends it

    def _realtime(self, k: int) -> bool:
        s = self._schedule
        if k == 0:  # the clock starts once the loop is closed: state 0 waits as in lockstep
            return self._lockstep(0) and s.closed(time.monotonic())
        step_at, overrun = s.due(k, time.monotonic())
        self._say(Said(warnings=overrun))
        self._say(self._publish(k))
        self._executor.spin_once(timeout_sec=0.0)  # take in what arrived, even when late
        self._spin_until(lambda: not self._ok(), step_at)
        return self._step(k)

    def _step(self, k: int) -> bool:
        said = self._schedule.step(k)
        self._say(said)
        return said.going_on
