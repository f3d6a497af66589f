"""A controller's /diagnostics values, as a pure object: its loop timing and what it answered.

The node hands over the wall times it measured (``now_s``, a monotonic clock; the law's
compute time) and the counts it keeps; ``report`` gives the status (warn, message) and the
values, in the order /diagnostics lists them (docs/graph.md). The timing is the node's view of
the loop: the gaps between /joint_states arrivals and the wait from a state's arrival to its
answer (the reference may come after the state), each the worst of the last report period;
the compute time over the last ``COMPUTE_WINDOW`` answers.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping

import numpy as np

from heli_core.signals import Array

COMPUTE_WINDOW = 1000  # answers the compute time's mean and max are over


class ControllerDiagnostics:
    """One run's timing and saturation (a new run: a new object)."""

    def __init__(self) -> None:
        self._compute_s: list[float] = []
        self._state_gaps_s: list[float] = []
        self._answer_waits_s: list[float] = []
        self._state_arrival: tuple[int, float] | None = None  # (stamp, wall time)
        self.saturated = 0  # answers with a motor at the saturation

    def state_arrived(self, stamp_ns: int, now_s: float) -> None:
        """An admitted state came at ``now_s``."""
        if self._state_arrival is not None:
            self._state_gaps_s.append(now_s - self._state_arrival[1])
        self._state_arrival = (stamp_ns, now_s)

    def answered(self, stamp_ns: int, now_s: float, compute_s: float, volts: Array,
                 saturation_volts: float) -> None:
        """The state at ``stamp_ns`` was answered with ``volts`` at ``now_s``."""
        self._compute_s.append(compute_s)
        if self._state_arrival is not None and self._state_arrival[0] == stamp_ns:
            self._answer_waits_s.append(now_s - self._state_arrival[1])
        if np.any(np.abs(volts) >= saturation_volts):
            self.saturated += 1

    def report(self, *, active: bool, answered: int, superseded: int, refused: Counter[str],
               refused_activation: str | None, sample_time_s: float,
               law_values: Mapping[str, object]) -> tuple[bool, str, dict[str, object]]:
        """(warn, message, values) for /diagnostics; the period's worst cases start again."""
        values: dict[str, object] = {"state": "active" if active else "inactive",
                                     "answered": answered,
                                     "saturation_time_s": f"{self.saturated * sample_time_s:.2f}"}
        if self._compute_s:
            self._compute_s = self._compute_s[-COMPUTE_WINDOW:]
            recent = np.asarray(self._compute_s) * 1e6
            values["compute_mean_us"] = f"{recent.mean():.1f}"
            values["compute_max_us"] = f"{recent.max():.1f}"
        # the last period's worst cases: which side of a late command was slow
        if self._state_gaps_s:
            values["state_gap_max_ms"] = f"{max(self._state_gaps_s) * 1e3:.1f}"
            self._state_gaps_s.clear()
        if self._answer_waits_s:
            values["answer_wait_max_ms"] = f"{max(self._answer_waits_s) * 1e3:.1f}"
            self._answer_waits_s.clear()
        n_refused = sum(refused.values())
        values["superseded_states"] = superseded
        values["refused_states"] = n_refused
        values.update(law_values)
        message = f"refused {dict(refused)} joint states" if n_refused else "ok"
        if refused_activation is not None and not active:
            message = f"activation refused: {refused_activation}"
        return n_refused > 0 or refused_activation is not None, message, values
