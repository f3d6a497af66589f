"""A graph that stays up across runs: started once, reset for each run (contract.run_protocol).

``PersistentGraph`` starts the recorder, the reference, both controllers and the plant as
processes (the orchestrator's Graph) with ``session: true``, and conducts their runs from an
rclpy node of its own (heli_sil.ros.conductor): reset, go, (stop), end until nothing of the
run is in flight, close; each run a SessionRun stepped through its Steps
(tools.session_run).
Each run is what a freshly started graph with the same parameters does (the session tests
compare the MAE), without the processes' start-up, the DDS discovery and the matching.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING

from heli_sil.contract.graph import JOINT_STATES, PLANT, RECORDER, VOLTAGES
from heli_sil.contract.run_params import (
    derived_settings,
    external_controller_env,
    write_params_file,
)
from heli_sil.contract.run_protocol import (
    Action,
    PersistentRun,
    PersistentRunResult,
    RunOrder,
    RunProtocolError,
    RunStatus,
    State,
    surplus,
    unmatched,
    unserved,
)
from heli_sil.ros.dds import graph_env
from heli_sil.tools.leases import DomainLease
from heli_sil.tools.session_run import (
    END_POLL_S,
    LOST_AFTER_S,
    PERSISTENT_GRAPH,
    RESEND_S,
    NodeDied,
    RunTimeout,
    SessionRun,
    Step,
    plan_run,
    still_missing,
    with_guest,
)
from heli_sil.tools.supervise import Graph, NodeProcess

if TYPE_CHECKING:  # made in _connect (rclpy)
    from heli_sil.ros.conductor import Conductor

# what callers import from here (a run's own types are contract.run_protocol's)
__all__ = ["NodeDied", "PersistentGraph", "PersistentRun", "PersistentRunResult", "RunTimeout"]


class PersistentGraph:
    """The session graph's processes and its conductor; use as a context manager."""

    def __init__(self, scenario_file: Path, out: IO[str] = sys.stdout,
                 domain_id: int | None = None, startup_timeout_s: float = 60.0,
                 order_timeout_s: float = 30.0, run_timeout_s: float = 3600.0) -> None:
        self.scenario_file = Path(scenario_file)
        self.order_timeout_s, self.run_timeout_s = order_timeout_s, run_timeout_s
        self._lease = DomainLease(domain_id)
        self._tmp = tempfile.TemporaryDirectory(prefix="heli-sil-session-")
        self._next_id = 0
        # the newest report of each run, node and state
        self._reports: dict[int, dict[str, dict[State, RunStatus]]] = {}
        self._names = [d.name for d in PERSISTENT_GRAPH.nodes]
        env = graph_env(dict(os.environ), self._lease.domain_id)
        params = Path(self._tmp.name) / "params.yaml"
        per_node = derived_settings(PERSISTENT_GRAPH)
        for c in PERSISTENT_GRAPH.controllers():
            per_node[c.name]["autostart"] = "inactive"  # each reset says who acts
        write_params_file(params, {"scenario_file": str(self.scenario_file), "mode": "lockstep",
                                   "session": True}, per_node)
        bindir = Path(sys.executable).parent
        self.graph = Graph([NodeProcess(d.name, [str(bindir / str(d.executable)), "--ros-args",
                                                 "--params-file", str(params)])
                            for d in PERSISTENT_GRAPH.start_order()], env, out, self._lease)
        self._conductor: Conductor | None = None
        try:
            self.graph.say(f"session graph: domain {self._lease.domain_id}")
            self.graph.start()
            self._connect(startup_timeout_s)
        except BaseException:
            self.close()
            raise

    def _connect(self, timeout_s: float) -> None:
        from heli_sil.ros.conductor import Conductor  # defers rclpy

        self._conductor = Conductor(self._lease.domain_id, self._on_report)
        n = len(self._names)
        self._wait(lambda: self._ros.connected(n), timeout_s,
                   "the session graph's nodes did not all connect")

    @property
    def _ros(self) -> Conductor:
        assert self._conductor is not None, "the conductor has left"
        return self._conductor

    def _on_report(self, text: str) -> None:
        try:
            status = RunStatus.from_json(text)
        except RunProtocolError as err:
            self.graph.say(f"ignoring a malformed report: {err}")
            return
        self._reports.setdefault(status.run_id, {}).setdefault(status.node, {})[
            status.state] = status

    def _wait(self, done: Callable[[], bool], timeout_s: float, what: str,
              every: Callable[[], None] | None = None, every_s: float = RESEND_S) -> None:
        """Spin until ``done()``, calling ``every()`` each ``every_s`` (else RunProtocolError).

        A node's death or the timeout ends the wait with a RunProtocolError naming it.
        """
        deadline = time.monotonic() + timeout_s
        next_every = time.monotonic() + every_s
        while not done():
            now = time.monotonic()
            if now > deadline:
                raise RunTimeout(f"{what} within {timeout_s} s")
            self._check_alive(what)
            if every is not None and now >= next_every:
                every()
                next_every = now + every_s
            self._ros.spin_once(0.002)

    def _check_alive(self, what: str) -> None:
        """NodeDied if the fork server or a node has died (the server first: the cause)."""
        server = self.graph.fork_server_exit()
        if server is not None:
            raise NodeDied("fork server", server, f"the fork server died ({server}) while "
                           f"waiting: {what}")
        dead = [n for n in self.graph.nodes if n.process is not None
                and n.process.poll() is not None]
        if dead:
            tail = "\n".join(f"  {line}" for line in list(dead[0].tail)[-8:])
            raise NodeDied(dead[0].name, dead[0].describe_exit(),
                           f"{dead[0].name} died ({dead[0].describe_exit()}) while waiting: "
                           f"{what}; its last output:\n{tail}")

    def _states(self, run_id: int, state: State, names: list[str]) -> bool:
        got = self._reports.get(run_id, {})
        errors = [r[State.ERROR] for r in got.values() if State.ERROR in r]
        if errors:
            raise RunProtocolError("; ".join(f"{r.node}: {r.detail}" for r in errors))
        return all(state in got.get(n, {}) for n in names)

    def _latest(self, run_id: int, state: State) -> dict[str, RunStatus]:
        """The newest ``state`` report of each node of run ``run_id`` that sent one."""
        return {n: r[state] for n, r in self._reports.get(run_id, {}).items() if state in r}

    def run(self, run: PersistentRun) -> PersistentRunResult:
        """One run, from reset to a closed bag (RunProtocolError if the graph cannot do it).

        With ``run.controller_cmd`` the user's node is started for this run, joins the
        session graph while ours stay inactive, and is stopped once the bag is closed; if it
        exits before, the run is stopped there and ``controller_exit`` says how.
        """
        state = plan_run(run, self._next_id, str(self.scenario_file))  # refused: no id used
        self._next_id += 1
        steps = {Step.READY: self._await_ready, Step.STEPPING: self._await_plant,
                 Step.DRAINING: self._await_drained, Step.CLOSING: self._await_closed}
        try:
            if state.guest is not None:
                state.ext = self._start_guest(run, state)
            self._ros.send(state.reset)
            while state.step is not Step.OVER:
                steps[state.step](state)
            # a node that died during the run without holding it up (the inactive controller,
            # or one that died as the run ended) is this run's fault, not the next one's:
            # every wait above returns before it looks, once its condition holds
            self._check_alive(f"{state.name}: after the bag was closed")
        finally:
            self._stop_guest(state)
        return self._result(state)

    def _ready_reports(self, state: SessionRun) -> dict[str, RunStatus]:
        return self._latest(state.run_id, State.READY)

    def _await_ready(self, state: SessionRun) -> None:
        """Every node ready and matched (a guest that never matches: the run goes, stops)."""
        def ready() -> bool:
            if not self._states(state.run_id, State.READY, self._names):
                return False
            if state.guest_gone():  # the run goes and is stopped at once: the bag closes
                return True
            got = self._ready_reports(state)
            return not unmatched(got, state.writers) and not unserved(got, state.readers)

        try:
            self._wait(ready, self.order_timeout_s, f"{state.name}: not every node was ready",
                       every=lambda: self._ros.send(state.reset))
        except RunTimeout as err:
            got = self._ready_reports(state)
            why = (f"readers short of writers (node: topic: (matched, writers)): "
                   f"{unmatched(got, state.writers)}; writers short of readers: "
                   f"{unserved(got, state.readers)}")
            if state.guest is None or not self._states(state.run_id, State.READY, self._names):
                raise RunProtocolError(f"{err}; {why}") from None
            state.unconnected = (f"did not connect to the graph within "
                                 f"{self.order_timeout_s} s ({why})")
        state.advance(Step.STEPPING)
        self._ros.send(RunOrder(state.run_id, Action.GO))

    def _await_plant(self, state: SessionRun) -> None:
        """The plant's done (a stop order first when the run is to end early)."""
        def plant_done() -> bool:
            if not state.stop_sent and (state.guest_gone() or state.unconnected is not None
                                        or (state.asked.stop is not None
                                            and state.asked.stop.is_set())):
                state.stop_sent = True
                self._ros.send(RunOrder(state.run_id, Action.STOP))
            return self._states(state.run_id, State.DONE, [PLANT.name])

        self._wait(plant_done, self.run_timeout_s, f"{state.name}: the plant did not finish")
        state.advance(Step.DRAINING)

    def _await_drained(self, state: SessionRun) -> None:
        """Every node done and every reader has all of the run (or it is lost)."""
        end = RunOrder(state.run_id, Action.END)
        self._ros.send(end)

        def drained() -> bool:
            if not self._states(state.run_id, State.DONE, self._names):
                return False
            short = still_missing(self._latest(state.run_id, State.DONE), state.guest)
            if short != state.short:
                state.short, state.short_since = short, time.monotonic()
            # a reliable keep-last reader that fell a whole depth behind has lost messages
            # for good: once nothing has moved for LOST_AFTER_S they count lost
            return not short or time.monotonic() - state.short_since > LOST_AFTER_S

        self._wait(drained, self.order_timeout_s, f"{state.name}: messages still in flight",
                   every=lambda: self._ros.send(end), every_s=END_POLL_S)
        state.lost = still_missing(self._latest(state.run_id, State.DONE), state.guest)
        if state.lost:
            self.graph.say(f"run {state.run_id}: messages lost (reader: topic: count): "
                           f"{state.lost}")
        state.advance(Step.CLOSING)

    def _await_closed(self, state: SessionRun) -> None:
        """The recorder has closed the bag."""
        close = RunOrder(state.run_id, Action.CLOSE)
        self._ros.send(close)
        self._wait(lambda: self._states(state.run_id, State.CLOSED, [RECORDER.name]),
                   self.order_timeout_s, f"{state.name}: the recorder did not close the bag",
                   every=lambda: self._ros.send(close))
        state.advance(Step.OVER)

    def _stop_guest(self, state: SessionRun) -> None:
        """Stop the external controller; say how it went if it left before its time."""
        ext = state.ext
        if ext is None:
            return
        if state.unconnected is not None:
            state.exited = state.unconnected
        elif state.guest_gone():
            tail = " | ".join(list(ext.tail)[-5:])
            state.exited = (f"exited: {ext.describe_exit()} before the end of the run; "
                            f"last output: {tail}")
        self.graph.stop(ext)
        if ext.reader is not None:
            ext.reader.join(timeout=2.0)

    def _result(self, state: SessionRun) -> PersistentRunResult:
        done = with_guest(self._latest(state.run_id, State.DONE), state.guest)
        closed = self._reports.pop(state.run_id)[RECORDER.name][State.CLOSED]
        self.graph.say(f"run {state.run_id}: {closed.detail}")
        extra = surplus(done)
        if extra:
            self.graph.say(f"run {state.run_id}: messages from outside the session: {extra}")
        plant = done[PLANT.name]
        return PersistentRunResult(state.run_id, plant.outcome, plant.run_summary(), done,
                                   state.times(), state.asked.bag_dir, state.lost, state.exited)

    def _start_guest(self, run: PersistentRun, state: SessionRun) -> NodeProcess:
        """Start the run's external controller, once the last one has left the graph.

        A controller that was stopped leaves DDS at once (a killed one: after its lease); the
        plant's match counts would count it until then, so the next one is started only once
        the conductor sees no writer of /voltages and no reader of /joint_states beyond ours.
        It gets the run's settings as ``heli-sil run`` gives them (docs/controller_contract.md).
        """
        ours_w, ours_r = PERSISTENT_GRAPH.writers(VOLTAGES), PERSISTENT_GRAPH.readers(JOINT_STATES)
        self._wait(lambda: self._ros.writers(VOLTAGES) <= ours_w
                   and self._ros.readers(JOINT_STATES) <= ours_r,
                   self.order_timeout_s, f"run {state.run_id}: the last external controller "
                   "did not leave the graph")
        params = Path(self._tmp.name) / f"run_{state.run_id}.yaml"
        write_params_file(params, {"scenario_file": str(self.scenario_file), "mode": "lockstep",
                                   **state.reset.values})
        assert run.controller_cmd is not None and state.guest is not None
        guest, spec = state.guest, state.spec
        node = NodeProcess(guest.name, list(run.controller_cmd))
        # its /voltages has our inactive controllers as readers too (they watch it for swaps)
        self.graph.start_one(node, env={**self.graph.env,
                                        **external_controller_env(spec, guest, params)})
        return node

    def close(self) -> None:
        """Stop the processes (the recorder last), shut the conductor down."""
        if self._conductor is not None:
            self._conductor.close()
            self._conductor = None
        self.graph.stop_all([d.name for d in PERSISTENT_GRAPH.stop_order()])
        for n in self.graph.nodes:
            if n.process is not None and n.process.poll() is None:
                n.process.kill()
        self._lease.release()
        self._tmp.cleanup()

    def __enter__(self) -> PersistentGraph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
