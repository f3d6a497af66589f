"""The plant node's own settings (besides the scenario's): declared, checked, typed.

``SETTINGS`` declares them as the node's read-only ROS parameters (name -> default,
description); ``PlantSettings.of`` turns the values the node read (a session's run: over
the start-up ones) into a frozen dataclass, refusing what the plant cannot run with
(ConfigError naming the value). Everything past the node's edge reads the dataclass.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum

from heli_core.config import ConfigError
from heli_sil.contract.graph import HAND_STARTED

_HAND_STARTED = HAND_STARTED.plant_counts()  # the defaults: a reference and a controller


class Mode(StrEnum):
    """How the plant steps: as fast as it is answered, or at 100 Hz of wall time."""

    LOCKSTEP = "lockstep"
    REALTIME = "realtime"


SETTINGS: dict[str, tuple[object, str]] = {
    "mode": ("lockstep", "lockstep or realtime"),
    "command_timeout_s": (0.05, "the newest valid command answers a state this much older than "
                          "the current one: apply 0 V (in the plant's samples) [unit: s]"),
    "lockstep_wait_s": (1.0, "lockstep: wall time to wait for the answer to a state before "
                        "the sample counts as missing [unit: s]"),
    "lockstep_speed_limit": (0.0, "lockstep: publish states at most this many times faster "
                             "than real time; 0: as fast as they are answered (a run to "
                             "watch, or one that waits on a person, need not burn a core)"),
    "startup_timeout_s": (30.0, "bound on waiting for the graph [unit: s]"),
    "linger_s": (0.0, "after the run, keep the publishers up this long or until stopped: Fast "
                 "DDS drops a gone writer's samples that a slow reader (the recorder) has not "
                 "taken yet; the orchestrator stops the recorder first [unit: s]"),
    "min_clock_subscribers": (_HAND_STARTED["min_clock_subscribers"],
                              "matched /clock subscriptions to wait for at start (the "
                              "reference follows /clock only on long runs: none by default)"),
    "min_command_publishers": (_HAND_STARTED["min_command_publishers"],
                               "matched /voltages publishers to wait for at start"),
    "fault_injection.nonfinite_state_at_s": (-1.0, "fault tests: corrupt the state with NaN "
                                             "at this simulated time; negative: never [unit: s]"),
}


def _number(values: Mapping[str, object], name: str, low: float, strict: bool) -> float:
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number) or (number <= low if strict else number < low):
        raise ConfigError(f"{name} must be a finite number {'>' if strict else '>='} {low:g}"
                          f"{' (0: none)' if name == 'lockstep_speed_limit' else ''}, got "
                          f"{number}")
    return number


def _count(values: Mapping[str, object], name: str) -> int:
    number = _number(values, name, 0.0, False)
    if number != int(number):
        raise ConfigError(f"{name} must be a whole number >= 0, got {number}")
    return int(number)


@dataclass(frozen=True)
class PlantSettings:
    """The plant's settings of one run, checked."""

    mode: Mode
    command_timeout_s: float
    lockstep_wait_s: float
    lockstep_speed_limit: float  # 0: none
    startup_timeout_s: float
    linger_s: float
    min_clock_subscribers: int
    min_command_publishers: int
    nonfinite_state_at_s: float  # fault_injection.nonfinite_state_at_s; negative: never

    @classmethod
    def of(cls, values: Mapping[str, object]) -> PlantSettings:
        """The settings of ``values`` (SETTINGS' names; missing ones take their defaults)."""
        v = {**{name: default for name, (default, _) in SETTINGS.items()}, **values}
        mode = v["mode"]
        if not isinstance(mode, str) or mode not in tuple(Mode):
            raise ConfigError(f"mode must be 'lockstep' or 'realtime', got {mode!r}")
        return cls(Mode(mode), _number(v, "command_timeout_s", 0.0, True),
                   _number(v, "lockstep_wait_s", 0.0, True),
                   _number(v, "lockstep_speed_limit", 0.0, False),
                   _number(v, "startup_timeout_s", 0.0, True),
                   _number(v, "linger_s", 0.0, False),
                   _count(v, "min_clock_subscribers"), _count(v, "min_command_publishers"),
                   _number(v, "fault_injection.nonfinite_state_at_s", -math.inf, False))

    @property
    def lockstep(self) -> bool:
        """Whether the plant steps in lockstep."""
        return self.mode is Mode.LOCKSTEP
