"""Runs through a graph that stays up: the orders, the reports and the rule that ends a run.

A persistent graph (``heli-sil montecarlo --through-graph``, ``bench montecarlo``) starts its
processes once; each run only resets them. The conductor (heli_sil.tools.persistent_graph) sends
orders on ``/heli_sil/run`` and the nodes answer on ``/heli_sil/run_status``, both
std_msgs/String holding JSON, so any ROS tool can watch a session (``ros2 topic echo``).

One run, in order (each step waits for the one before):

1. ``reset``: every node rebuilds its state for the run (scenario, seed, its own settings,
   the recorder a new bag) and reports ``ready``.
2. ``go``: the reference publishes the run's circle, the plant steps; diagnostics start.
3. The plant reports ``done`` after its last sample (or a fault, or a ``stop`` order), with
   its RunSummary (``summary``, a JSON object: heli_sil.contract.run_summary).
4. ``end``: every node stops publishing for the run and reports ``done`` with its tally: the
   messages it published and received, per topic. The conductor asks again until every
   reader has received every message of the run (``missing`` is empty): the next run starts
   with nothing of this one still in flight, so it cannot be touched by it.
5. ``close``: the recorder finishes the bag and reports ``closed``.

This module is plain code (no rclpy): the messages' JSON and the tally rule.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Any, Protocol

from heli_core.errors import HeliSilError
from heli_sil.contract.run_summary import RunSummary, RunSummaryError

RUN_TOPIC = "/heli_sil/run"  # the conductor's orders (transient local: a late node sees them)
STATUS_TOPIC = "/heli_sil/run_status"  # the nodes' reports



class Action(StrEnum):
    """What an order asks (its JSON spells the value)."""

    RESET = "reset"
    GO = "go"
    STOP = "stop"
    END = "end"
    CLOSE = "close"


class State(StrEnum):
    """What a report says of its node."""

    READY = "ready"
    DONE = "done"
    CLOSED = "closed"
    ERROR = "error"


class Outcome(StrEnum):
    """How the plant's run ended (its done reports; none before)."""

    NONE = ""
    COMPLETE = "complete"  # every sample of the run
    FAULT = "fault"  # the plant's fault (heli_sil.contract.plant_loop) ended it
    STOPPED = "stopped"  # a stop order, or a signal


def _member(kind: type[StrEnum], value: Any, what: str) -> Any:
    """``kind(value)``, or a RunProtocolError naming the allowed values."""
    try:
        return kind(value)
    except ValueError:
        allowed = tuple(m.value for m in kind)
        raise RunProtocolError(f"{what} must be one of {allowed}, got {value!r}") from None


class RunProtocolError(HeliSilError, ValueError):
    """An order or a report that does not follow the protocol."""


@dataclass(frozen=True)
class RunOrder:
    """What the conductor asks of every node for run ``run_id``.

    ``values`` are node parameters for every node (scenario leaves, ``seed``, ...), over the
    scenario file; ``per_node`` those of single nodes (a controller's ``autostart``, the swap
    times). Only ``reset`` needs them; other actions carry the run_id (``close`` also the bag).
    """

    run_id: int
    action: Action
    scenario_file: str = ""
    values: dict[str, Any] = field(default_factory=dict)
    per_node: dict[str, dict[str, Any]] = field(default_factory=dict)
    bag_dir: str = ""
    run_info: str = "{}"

    def settings(self, node: str) -> dict[str, Any]:
        """The run's parameters as node ``node`` sees them: its own ones win."""
        return {**self.values, **self.per_node.get(node, {})}

    def to_json(self) -> str:
        """The order as the JSON of a std_msgs/String."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> RunOrder:
        """Parse an order, naming what is wrong with it (RunProtocolError)."""
        order: RunOrder = _build(cls, text, "order")
        if not isinstance(order.run_id, int) or order.run_id < 0:
            raise RunProtocolError(f"order run_id must be an int >= 0, got {order.run_id!r}")
        order = replace(order, action=_member(Action, order.action, "order action"))
        if order.action is Action.RESET and not isinstance(order.values, dict):
            raise RunProtocolError("a reset order's values must be an object")
        return order


@dataclass(frozen=True)
class RunStatus:
    """A node's report about run ``run_id``.

    ``published``/``received`` count the node's messages of the run per topic (received:
    every topic it subscribes, zeros too); ``detail`` is free text (an error, the recorder's
    bag), ``outcome`` the plant's end: ``complete``, ``fault`` or ``stopped``, and ``summary``
    the plant's RunSummary of the run (in its ``done`` reports; None in the others'). A ready
    report says in ``matched`` how many publishers each of the node's subscriptions has
    matched: a reliable reader drops what a writer it has not matched yet sends (and gets it
    again only on the writer's next heartbeat, seconds later), so a run starts only once
    every reader has matched every writer (``unmatched``). Discovery is not symmetric: a
    reader can know a writer that does not know it yet, and what that writer sends is lost to
    it, so the report also says in ``serving`` how many subscriptions each of the node's
    publishers has matched (``unserved``).
    """

    node: str
    run_id: int
    state: State
    published: dict[str, int] = field(default_factory=dict)
    received: dict[str, int] = field(default_factory=dict)
    detail: str = ""
    outcome: Outcome = Outcome.NONE
    matched: dict[str, int] = field(default_factory=dict)
    serving: dict[str, int] = field(default_factory=dict)
    summary: RunSummary | None = None

    def to_json(self) -> str:
        """The report as the JSON of a std_msgs/String (``summary``: a JSON object)."""
        return json.dumps(asdict(self), sort_keys=True)

    def run_summary(self) -> RunSummary:
        """The plant's RunSummary in this report (RunProtocolError: it carries none)."""
        if self.summary is None:
            raise RunProtocolError(f"{self.node}'s {self.state} report of run {self.run_id} "
                                   "carries no run summary")
        return self.summary

    @classmethod
    def from_json(cls, text: str) -> RunStatus:
        """Parse a report (RunProtocolError when it is not one)."""
        status: RunStatus = _build(cls, text, "report")
        status = replace(status, state=_member(State, status.state, "report state"),
                         outcome=_member(Outcome, status.outcome, "report outcome"))
        if status.summary is not None:
            try:
                summary = RunSummary.from_dict(status.summary)
            except RunSummaryError as err:
                raise RunProtocolError(f"{status.node}'s report: {err}") from None
            status = replace(status, summary=summary)
        return status


def _build(cls: Any, text: str, what: str) -> Any:
    """An order or report from its JSON text, naming what is wrong (RunProtocolError)."""
    try:
        return cls(**_object(text, what))
    except TypeError as err:
        raise RunProtocolError(f"{what} fields: {err}") from None


def _object(text: str, what: str) -> dict[str, Any]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise RunProtocolError(f"{what} is not JSON: {err}") from None
    if not isinstance(data, dict):
        raise RunProtocolError(f"{what} must be a JSON object, got {type(data).__name__}")
    return data


@dataclass
class Tally:
    """The messages one node published and received in the current run, per topic."""

    subscribed: tuple[str, ...] = ()
    published: Counter[str] = field(default_factory=Counter)
    received: Counter[str] = field(default_factory=Counter)

    def reset(self) -> None:
        """A new run: every count back to zero."""
        self.published.clear()
        self.received.clear()

    def report(self, node: str, run_id: int, state: State, detail: str = "",
               outcome: Outcome = Outcome.NONE, summary: RunSummary | None = None) -> RunStatus:
        """The tally as a report (``received`` lists every subscribed topic)."""
        received = {t: self.received.get(t, 0) for t in self.subscribed}
        received.update(self.received)
        return RunStatus(node, run_id, state, dict(self.published), received, detail, outcome,
                         summary=summary)


def missing(reports: dict[str, RunStatus]) -> dict[str, dict[str, int]]:
    """{reader: {topic: messages not yet received}} over the nodes' ``done`` reports.

    Every message a node of the session published in the run must have reached every node
    that subscribes its topic; a node that subscribes a topic nobody published counts zero.
    """
    sent: Counter[str] = Counter()
    for r in reports.values():
        sent.update(r.published)
    out: dict[str, dict[str, int]] = {}
    for name, r in reports.items():
        short = {t: sent[t] - n for t, n in r.received.items() if n < sent[t]}
        if short:
            out[name] = short
    return out


def unmatched(reports: dict[str, RunStatus], writers: dict[str, int]
              ) -> dict[str, dict[str, tuple[int, int]]]:
    """{node: {topic: (matched, writers)}} of the readers that miss a writer of their topic.

    ``writers`` is how many nodes publish each topic (GraphSpec.writers); topics it does not
    name are not checked.
    """
    out: dict[str, dict[str, tuple[int, int]]] = {}
    for name, r in reports.items():
        short = {t: (n, writers[t]) for t, n in r.matched.items()
                 if t in writers and n < writers[t]}
        if short:
            out[name] = short
    return out


def unserved(reports: dict[str, RunStatus], readers: dict[str, dict[str, int]]
             ) -> dict[str, dict[str, tuple[int, int]]]:
    """{node: {topic: (matched, readers)}} of the writers that miss a reader of their topic.

    ``readers[node][topic]`` is how many other nodes read what ``node`` publishes on
    ``topic``; topics it does not name are not checked.
    """
    out: dict[str, dict[str, tuple[int, int]]] = {}
    for name, r in reports.items():
        need = readers.get(name, {})
        short = {t: (r.serving.get(t, 0), n) for t, n in need.items()
                 if r.serving.get(t, 0) < n}
        if short:
            out[name] = short
    return out


def surplus(reports: dict[str, RunStatus]) -> dict[str, dict[str, int]]:
    """{reader: {topic: messages received beyond what the session published}}.

    Non-zero only when something outside the session publishes on its topics (a user's
    node on the same domain): the run is then not what the orders describe.
    """
    sent: Counter[str] = Counter()
    for r in reports.values():
        sent.update(r.published)
    out: dict[str, dict[str, int]] = {}
    for name, r in reports.items():
        extra = {t: n - sent[t] for t, n in r.received.items() if n > sent[t]}
        if extra:
            out[name] = extra
    return out


class StopFlag(Protocol):
    """An Event (threading's or multiprocessing's): once set, the run stops where it is."""

    def is_set(self) -> bool:  # noqa: D102
        ...


@dataclass(frozen=True)
class PersistentRun:
    """One run of a session: what ``heli-sil run`` would be asked (lockstep)."""

    controller: str
    seed: int
    bag_dir: Path
    run_info: str = "{}"
    duration_s: float | None = None
    overrides: dict[str, object] = field(default_factory=dict)  # node parameters
    swap_to: str | None = None  # the other controller takes over at swap_at_s
    swap_at_s: float | None = None
    stop: StopFlag | None = None
    # a user's controller node (argv) acts in this run instead of ours; ``controller`` is then
    # its label. It is started for the run and stopped after it (it knows no reset order)
    controller_cmd: list[str] | None = None
    number: int | None = None  # what errors call the run (a study's run number); else its id


@dataclass(frozen=True)
class RunTimes:
    """The wall time (s) of each step of a run.

    Reset (until every node is ready), the run itself (go to the plant's done), end (the
    draining) and close (the bag).
    """

    reset_s: float
    run_s: float
    end_s: float
    close_s: float

    @property
    def overhead_s(self) -> float:
        """What the run cost besides stepping."""
        return self.reset_s + self.end_s + self.close_s


@dataclass
class PersistentRunResult:
    """How a run went: the plant's outcome and summary, every node's last report, timings."""

    run_id: int
    outcome: Outcome
    summary: RunSummary  # the plant's, from its done report
    reports: dict[str, RunStatus]
    wall_s: RunTimes
    bag_dir: Path
    lost: dict[str, dict[str, int]] = field(default_factory=dict)  # reader: topic: count
    # an external controller that exited before it was stopped (how, its last output), or
    # that never connected: what went wrong, said after "the controller "
    controller_exit: str | None = None

    @property
    def overhead_s(self) -> float:
        """What the run cost besides stepping: reset, end (draining) and closing the bag."""
        return self.wall_s.overhead_s


class GraphOfRuns(Protocol):
    """A graph that stays up and does runs one at a time (heli_sil.tools.persistent_graph)."""

    def run(self, run: PersistentRun) -> PersistentRunResult:
        """One run, from reset to a closed bag (RunProtocolError if the graph cannot)."""
