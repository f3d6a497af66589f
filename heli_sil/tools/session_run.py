"""One run of a graph that stays up, as data: its plan, its Steps, the rule for a guest.

heli_sil.tools.persistent_graph steps a ``SessionRun`` through its ``Step``s (READY,
STEPPING, DRAINING, CLOSING, OVER), each a wait for reports (heli_sil.contract.run_protocol).
What a run is (its orders, who must match whom, how an external controller's messages are
counted) is decided here, before anything is sent: ``plan_run``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum

from heli_sil.contract.graph import (
    CLOCK,
    CONTROLLERS,
    PLANT,
    RECORDER,
    REFERENCE_NODE,
    TOPIC_TYPES,
    VOLTAGES,
    GraphSpec,
    NodeDecl,
    external_controller_decl,
)
from heli_sil.contract.run_protocol import (
    Action,
    PersistentRun,
    RunOrder,
    RunProtocolError,
    RunStatus,
    RunTimes,
    State,
    missing,
)
from heli_sil.tools.supervise import NodeProcess


class RunTimeout(RunProtocolError):
    """An order not answered in time."""


class NodeDied(RunProtocolError):
    """A process of the graph died (a node, or the fork server that forked them)."""

    def __init__(self, node: str, how: str, message: str) -> None:
        super().__init__(message)
        self.node, self.how = node, how  # "heli_plant", "killed by SIGKILL"


PERSISTENT_GRAPH = GraphSpec((RECORDER, REFERENCE_NODE, CONTROLLERS["pid"], CONTROLLERS["nnpd"],
                           PLANT))
RESEND_S = 0.1  # a reset not answered by every node (matched) is sent again
END_POLL_S = 0.005  # the end order is repeated this often until nothing is in flight
# a reader's missing count unmoved for this long is lost: 1 s was too short with two graphs
# on 2 cores (a starved recorder took the "lost" messages later, into the next run's bag)
LOST_AFTER_S = 10.0


def readers_of(spec: GraphSpec, nodes: tuple[NodeDecl, ...]) -> dict[str, dict[str, int]]:
    """How many others in ``spec`` read what each of ``nodes`` publishes (/clock: none)."""
    return {d.name: {t: spec.readers(t, besides=d) for t in d.publishes if t != CLOCK}
            for d in nodes}


class Step(Enum):
    """Where a run is: each waits for what its name says, in this order."""

    READY = "reset"  # every node ready for the run, every reader matched
    STEPPING = "run"  # the plant steps until its done (a stop order on the way, if asked)
    DRAINING = "end"  # every reader has every message of the run (or they count lost)
    CLOSING = "close"  # the recorder has closed the bag
    OVER = "over"


@dataclass
class SessionRun:
    """One run's state as the conductor steps it through its Steps."""

    asked: PersistentRun  # what the caller asked for
    run_id: int
    name: str  # what errors call it
    reset: RunOrder
    guest: NodeDecl | None  # an external controller's declaration
    spec: GraphSpec  # the run's graph: ours, and the guest if it has one
    writers: dict[str, int]  # per topic, the run's graph's
    readers: dict[str, dict[str, int]]  # per node and topic it publishes
    step: Step = Step.READY
    marks: list[float] = field(default_factory=lambda: [time.monotonic()])
    ext: NodeProcess | None = None  # the external controller's process
    unconnected: str | None = None  # a guest that never matched: the run goes, stops at once
    stop_sent: bool = False
    short: dict[str, dict[str, int]] | None = None  # what readers missed at the last look
    short_since: float = 0.0  # ... unchanged since then
    lost: dict[str, dict[str, int]] = field(default_factory=dict)
    exited: str | None = None  # how the external controller ended, if before its time

    def guest_gone(self) -> bool:
        """The external controller exited before it was stopped."""
        return (self.ext is not None and self.ext.process is not None
                and self.ext.process.poll() is not None)

    def advance(self, to: Step) -> None:
        """The step's condition holds: on to ``to``, its time marked."""
        self.marks.append(time.monotonic())
        self.step = to

    def times(self) -> RunTimes:
        """The wall time of each step (reset, run, end, close)."""
        m = self.marks
        return RunTimes(m[1] - m[0], m[2] - m[1], m[3] - m[2], m[4] - m[3])


def plan_run(run: PersistentRun, run_id: int, scenario_file: str) -> SessionRun:
    """The run's orders and counts, checked (RunProtocolError: not one this graph does)."""
    external = run.controller_cmd is not None
    if not external and (run.controller not in CONTROLLERS or (
            run.swap_to is not None and run.swap_to not in CONTROLLERS)):
        raise RunProtocolError(f"unknown controller in {run.controller!r} / {run.swap_to!r}")
    if external and run.swap_to is not None:
        raise RunProtocolError("a swap needs two of our controllers, not an external one")
    values: dict[str, object] = {"seed": run.seed, **run.overrides}
    if run.duration_s is not None:
        values["duration_s"] = run.duration_s
    per_node: dict[str, dict[str, object]] = {
        c.name: {"autostart": "active" if c.law == run.controller else "inactive"}
        for c in PERSISTENT_GRAPH.controllers()}
    if run.swap_to is not None and run.swap_to != run.controller:
        per_node[CONTROLLERS[run.controller].name]["swap.deactivate_at_s"] = run.swap_at_s
        per_node[CONTROLLERS[run.swap_to].name]["swap.activate_at_s"] = run.swap_at_s
    reset = RunOrder(run_id, Action.RESET, scenario_file, values, per_node, str(run.bag_dir),
                     run.run_info)
    guest = external_controller_decl() if external else None
    spec = GraphSpec((*PERSISTENT_GRAPH.nodes, guest)) if guest is not None else PERSISTENT_GRAPH
    return SessionRun(run, run_id, f"run {run_id if run.number is None else run.number}",
                      reset, guest, spec, {t: spec.writers(t) for t in TOPIC_TYPES},
                      readers_of(spec, PERSISTENT_GRAPH.nodes))


def with_guest(done: dict[str, RunStatus], guest: NodeDecl | None) -> dict[str, RunStatus]:
    """The done reports, with one for the external controller if the run had one.

    It sends no reports; the plant reads every /voltages, so what the plant received
    beyond what our nodes published is what it published: the recorder and our
    controllers must have received as many (``missing``).
    """
    if guest is None or PLANT.name not in done:
        return done
    ours = sum(r.published.get(VOLTAGES, 0) for r in done.values())
    sent = done[PLANT.name].received.get(VOLTAGES, 0) - ours
    return {**done, guest.name: RunStatus(guest.name, done[PLANT.name].run_id, State.DONE,
                                          published={VOLTAGES: max(0, sent)})}


def still_missing(done: dict[str, RunStatus], guest: NodeDecl | None
                  ) -> dict[str, dict[str, int]]:
    """What readers still miss (``missing``), the guest's /voltages counted too.

    An external controller matches the plant and the recorder before it sends (the
    contract), not our inactive controllers, which only watch /voltages for a swap such a
    run cannot have: what they miss of it is not counted.
    """
    short = missing(with_guest(done, guest))
    if guest is None:
        return short
    ours = {c.name for c in PERSISTENT_GRAPH.controllers()}
    return {n: rest for n, topics in short.items()
            if (rest := {t: k for t, k in topics.items()
                         if not (n in ours and t == VOLTAGES)})}
