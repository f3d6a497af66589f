"""The plant's account of one run, as data: ``RunSummary`` (no rclpy, no numpy).

The plant computes it at the end of every run (heli_sil.contract.plant_loop.summary_of),
logs ``line()`` (the ``done: ...`` line users read), publishes ``to_json()`` on
``/heli_plant/run_summary`` (heli_sil.contract.graph.RUN_SUMMARY, std_msgs/String, transient
local: a reader that comes late still gets the last run's), writes it to the file
``$HELI_SIL_RUN_SUMMARY_FILE`` names (the orchestrator's) and, in a graph that stays up,
sends it in its ``done`` report (heli_sil.contract.run_protocol.RunStatus.summary). The
orchestrator learns from it that a run is over; the Monte Carlo (``problems``) and the
benchmarks read its fields. Nobody parses the line.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from heli_core.errors import HeliSilError

STEADY_FROM = 100  # the first samples carry the graph's warm-up (matching, first answers)
# A process that started the plant (the orchestrator) learns its RunSummary from this file,
# written once the run's last sample is done: a DDS participant of its own in the graph's
# domain made ros2cli-like inspection of a live graph list a changing part of its topics
# (Fast DDS discovery on LOCALHOST with one participant more), so it does not join
SUMMARY_FILE_ENV = "HELI_SIL_RUN_SUMMARY_FILE"


def not_started_file(summary_path: str | os.PathLike[str]) -> Path:
    """Beside the summary file: the run has not begun while it exists (a fact, not a log line).

    The orchestrator writes it before it starts our plant; the plant removes it once the graph
    is ready, before its first state. A node that dies while it is still there died before the
    body moved: the run ends at once, with nothing to land (issue 38). A rig's own driver does
    not know of it and is not given one: after a death its body is landed as before.
    """
    return Path(str(summary_path) + ".not_started")


class RunSummaryError(HeliSilError, ValueError):
    """A run summary's JSON that is not one: what is wrong with it."""


@dataclass(frozen=True)
class Jitter:
    """The real-time loop's period jitter |period - T| (ms) and its schedule's slips."""

    p50_ms: float
    p99_ms: float
    max_ms: float
    overruns: int  # the plant itself fell more than a period behind and slipped
    slipped_s: float  # wall time lost to those overruns


@dataclass(frozen=True)
class RunSummary:
    """What one plant run did: its samples, what went wrong, its timing and CPU.

    ``states`` were published; each sample applied a command (``commands_applied``) or not
    (``missing``: unanswered in time; ``timeout_samples``: 0 V after the command timeout);
    ``late`` answers came after their sample; ``rejected`` counts refused commands by reason
    (heli_sil.contract.commands). ``fault`` is the PlantFault's text and ``fault_time_s`` its
    time when one stopped the run. ``steady_rate`` is samples per wall second from state
    STEADY_FROM on (None: too short), ``jitter`` the real-time loop's (None in lockstep),
    ``cpu_us_per_sample`` the plant process's CPU per sample of this run (None: < 2 samples).
    """

    states: int
    commands_applied: int
    missing: int
    late: int
    timeout_samples: int
    rejected: dict[str, int] = field(default_factory=dict)
    simulated_s: float = 0.0
    wall_s: float = 0.0
    steady_rate: float | None = None
    jitter: Jitter | None = None
    fault: str | None = None
    fault_time_s: float | None = None
    cpu_us_per_sample: float | None = None
    foreign_writers: list[str] = field(default_factory=list)  # contract.graph_writers

    def line(self) -> str:
        """The plant's last log line of the run (``done: N states, ...``)."""
        rejected = dict(self.rejected) or 0
        ratio = self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf
        text = (f"done: {self.states} states, {self.commands_applied} commands applied, "
                f"{self.missing} missing, {self.late} late, {self.timeout_samples} samples at "
                f"0 V (timeout), rejected {rejected}; {self.simulated_s:.2f} s simulated in "
                f"{self.wall_s:.2f} s wall ({ratio:.1f}x real time)")
        if self.steady_rate is not None:
            text += f"; steady {self.steady_rate:.0f} samples/s (from state {STEADY_FROM} on)"
        if (j := self.jitter) is not None:
            text += (f"; loop period jitter p50 {j.p50_ms:.3f} ms, p99 {j.p99_ms:.3f} ms, "
                     f"max {j.max_ms:.3f} ms; {j.overruns} overruns ({j.slipped_s:.3f} s "
                     "slipped)")
        if self.fault_time_s is not None:
            text += f"; stopped by a fault at t = {self.fault_time_s:.2f} s"
        return text

    def problems(self) -> str | None:
        """What went wrong in the run; None if nothing did.

        Nothing: every sample was answered in time by a valid command, no fault stopped it.
        A Monte Carlo marks such a run failed with this reason (a controller that crashed,
        timed out or sent rejected commands), rather than averaging it in.
        """
        found = [f"{n} {what}" for n, what in ((self.missing, "samples missing"),
                                               (self.timeout_samples,
                                                "samples at 0 V (timeout)")) if n]
        if self.rejected:
            found.append(f"commands rejected {dict(self.rejected)}")
        if self.fault_time_s is not None:
            found.append(f"stopped by a fault at t = {self.fault_time_s:.2f} s")
        found += [f"foreign writers: {w}" for w in self.foreign_writers]
        return "; ".join(found) or None

    def to_dict(self) -> dict[str, Any]:
        """The summary as a JSON-ready object (``from_dict`` reads it back)."""
        return asdict(self)

    def to_json(self) -> str:
        """The summary as the JSON of a std_msgs/String."""
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> RunSummary:
        """Parse a summary's JSON, naming what is wrong with it (RunSummaryError)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise RunSummaryError(f"a run summary is not JSON: {err}") from None
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: object) -> RunSummary:
        """A summary from its JSON object, every field checked (RunSummaryError)."""
        if not isinstance(data, dict):
            raise RunSummaryError(f"a run summary must be a JSON object, got "
                                  f"{type(data).__name__}")
        names = {f.name for f in fields(cls)}
        unknown, absent = sorted(set(data) - names), sorted(
            f.name for f in fields(cls) if f.name in _COUNTS and f.name not in data)
        if unknown or absent:
            raise RunSummaryError(f"a run summary's fields: unknown {unknown}, missing "
                                  f"{absent}")
        for name in _COUNTS:
            _check(name, data[name], int)
            if data[name] < 0:
                raise RunSummaryError(f"a run summary's {name} must be >= 0, got {data[name]}")
        for name in ("simulated_s", "wall_s"):
            _check(name, data.get(name, 0.0), float)
        for name in ("steady_rate", "fault_time_s", "cpu_us_per_sample"):
            _check(name, data.get(name), float, optional=True)
        _check("fault", data.get("fault"), str, optional=True)
        rejected = data.get("rejected", {})
        if not isinstance(rejected, dict) or not all(
                isinstance(k, str) and _is(v, int) for k, v in rejected.items()):
            raise RunSummaryError(f"a run summary's rejected must map reasons to counts, got "
                                  f"{rejected!r}")
        foreign = data.get("foreign_writers", [])
        if not isinstance(foreign, list) or not all(isinstance(w, str) for w in foreign):
            raise RunSummaryError(f"a run summary's foreign_writers must be a list of texts, "
                                  f"got {foreign!r}")
        jitter = data.get("jitter")
        if jitter is not None:
            if not isinstance(jitter, dict) or set(jitter) != {f.name for f in fields(Jitter)}:
                raise RunSummaryError(f"a run summary's jitter must be an object with "
                                      f"{sorted(f.name for f in fields(Jitter))}, got "
                                      f"{jitter!r}")
            _check("jitter.overruns", jitter["overruns"], int)
            for name in ("p50_ms", "p99_ms", "max_ms", "slipped_s"):
                _check(f"jitter.{name}", jitter[name], float)
            jitter = Jitter(**jitter)
        return cls(**{**data, "rejected": dict(rejected), "jitter": jitter})


_COUNTS = ("states", "commands_applied", "missing", "late", "timeout_samples")  # required


def _is(value: object, kind: type) -> bool:
    """JSON's kinds: a count is an int (not a bool), a number an int or a float."""
    if isinstance(value, bool):
        return False
    return isinstance(value, int | float) if kind is float else isinstance(value, kind)


def _check(name: str, value: object, kind: type, optional: bool = False) -> None:
    if optional and value is None:
        return
    if not _is(value, kind):
        what = {int: "an integer", float: "a number", str: "a string"}[kind]
        raise RunSummaryError(f"a run summary's {name} must be {what}"
                              f"{' or null' if optional else ''}, got {value!r}")


def write_summary_file(summary: RunSummary, path: str | os.PathLike[str]) -> None:
    """``summary`` as JSON at ``path``, whole or not at all (written aside, then renamed)."""
    target = Path(path)
    aside = target.with_name(target.name + ".part")
    aside.write_text(summary.to_json(), encoding="utf-8")
    os.replace(aside, target)


def run_started() -> None:
    """A plant that an orchestrator started (SUMMARY_FILE_ENV), ready: the marker goes."""
    if path := os.environ.get(SUMMARY_FILE_ENV):
        not_started_file(path).unlink(missing_ok=True)


def summary_for_orchestrator(summary: RunSummary) -> None:
    """The run's summary into the file of the orchestrator that started the plant, if any."""
    if path := os.environ.get(SUMMARY_FILE_ENV):
        write_summary_file(summary, path)


def read_summary_file(path: str | os.PathLike[str]) -> RunSummary | None:
    """The RunSummary at ``path``; None while there is none (RunSummaryError if malformed)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    return RunSummary.from_json(text)
