"""A graph that stays up across runs: started once, reset for each run (contract.run_protocol).

``PersistentGraph`` starts the recorder, the reference, both controllers and the plant as
processes (the orchestrator's Graph) with ``session: true``, and conducts their runs from an
rclpy node of its own: reset, go, (stop), end until nothing of the run is in flight, close.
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
from typing import IO, Any

from heli_sil.contract.graph import (
    CLOCK,
    CONTROLLERS,
    JOINT_STATES,
    PLANT,
    RECORDER,
    REFERENCE_NODE,
    TOPIC_TYPES,
    VOLTAGES,
    GraphSpec,
    NodeDecl,
    external_controller_decl,
)
from heli_sil.contract.run_params import (
    derived_settings,
    external_controller_env,
    write_params_file,
)
from heli_sil.contract.run_protocol import (
    PersistentRun,
    PersistentRunResult,
    RunOrder,
    RunProtocolError,
    RunStatus,
    missing,
    surplus,
    unmatched,
    unserved,
)
from heli_sil.ros.dds import graph_env
from heli_sil.tools.leases import DomainLease
from heli_sil.tools.supervise import Graph, NodeProcess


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


def _readers_of(spec: GraphSpec, nodes: tuple[NodeDecl, ...]) -> dict[str, dict[str, int]]:
    """How many others in ``spec`` read what each of ``nodes`` publishes (/clock: none)."""
    return {d.name: {t: spec.readers(t, besides=d) for t in d.publishes if t != CLOCK}
            for d in nodes}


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
        self._reports: dict[int, dict[str, dict[str, RunStatus]]] = {}
        self._names = [d.name for d in PERSISTENT_GRAPH.nodes]
        # how many others read what each node publishes; /clock has none to wait for (the
        # reference follows it only on long runs, and a missed tick is sent again next sample)
        self._readers = _readers_of(PERSISTENT_GRAPH, PERSISTENT_GRAPH.nodes)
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
        self._context: Any = None
        try:
            self.graph.say(f"session graph: domain {self._lease.domain_id}")
            self.graph.start()
            self._connect(startup_timeout_s)
        except BaseException:
            self.close()
            raise

    def _connect(self, timeout_s: float) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from std_msgs.msg import String

        # defers rclpy
        from heli_sil.contract.run_protocol import RUN_TOPIC, STATUS_TOPIC
        from heli_sil.ros.common import graph_qos
        from heli_sil.ros.run_link import RUN_QOS_DEPTH
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=self._lease.domain_id)
        self._node = rclpy.create_node("heli_sil_conductor", context=self._context)
        qos = graph_qos(RUN_QOS_DEPTH)
        self._pub = self._node.create_publisher(String, RUN_TOPIC, qos)
        self._sub = self._node.create_subscription(String, STATUS_TOPIC, self._on_status, qos)
        self._string = String
        self._executor = EventsExecutor(context=self._context)
        self._executor.add_node(self._node)
        n = len(self._names)
        self._wait(lambda: self._pub.get_subscription_count() >= n
                   and self._sub.get_publisher_count() >= n, timeout_s,
                   "the session graph's nodes did not all connect")

    def _on_status(self, msg: Any) -> None:
        try:
            status = RunStatus.from_json(msg.data)
        except RunProtocolError as err:
            self.graph.say(f"ignoring a malformed report: {err}")
            return
        self._reports.setdefault(status.run_id, {}).setdefault(status.node, {})[
            status.state] = status

    def _send(self, order: RunOrder) -> None:
        self._pub.publish(self._string(data=order.to_json()))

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
            self._executor.spin_once(timeout_sec=0.002)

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

    def _states(self, run_id: int, state: str, names: list[str]) -> bool:
        got = self._reports.get(run_id, {})
        errors = [r["error"] for r in got.values() if "error" in r]
        if errors:
            raise RunProtocolError("; ".join(f"{r.node}: {r.detail}" for r in errors))
        return all(state in got.get(n, {}) for n in names)

    def _done(self, run_id: int) -> dict[str, RunStatus]:
        """The newest done report of each node of run ``run_id``."""
        return {n: r["done"] for n, r in self._reports.get(run_id, {}).items() if "done" in r}

    def run(self, run: PersistentRun) -> PersistentRunResult:
        """One run, from reset to a closed bag (RunProtocolError if the graph cannot do it).

        With ``run.controller_cmd`` the user's node is started for this run, joins the
        session graph while ours stay inactive, and is stopped once the bag is closed; if it
        exits before, the run is stopped there and ``controller_exit`` says how.
        """
        external = run.controller_cmd is not None
        if not external and (run.controller not in CONTROLLERS or (
                run.swap_to is not None and run.swap_to not in CONTROLLERS)):
            raise RunProtocolError(f"unknown controller in {run.controller!r} / {run.swap_to!r}")
        if external and run.swap_to is not None:
            raise RunProtocolError("a swap needs two of our controllers, not an external one")
        run_id, self._next_id = self._next_id, self._next_id + 1
        name = f"run {run_id if run.number is None else run.number}"
        values: dict[str, object] = {"seed": run.seed, **run.overrides}
        if run.duration_s is not None:
            values["duration_s"] = run.duration_s
        per_node: dict[str, dict[str, object]] = {
            c.name: {"autostart": "active" if c.law == run.controller else "inactive"}
            for c in PERSISTENT_GRAPH.controllers()}
        if run.swap_to is not None and run.swap_to != run.controller:
            per_node[CONTROLLERS[run.controller].name]["swap.deactivate_at_s"] = run.swap_at_s
            per_node[CONTROLLERS[run.swap_to].name]["swap.activate_at_s"] = run.swap_at_s
        reset = RunOrder(run_id, "reset", str(self.scenario_file), values, per_node,
                         str(run.bag_dir), run.run_info)
        plant, recorder = PLANT.name, RECORDER.name
        guest = external_controller_decl() if external else None
        spec = (GraphSpec((*PERSISTENT_GRAPH.nodes, guest)) if guest is not None
                else PERSISTENT_GRAPH)
        writers = {t: spec.writers(t) for t in TOPIC_TYPES}
        readers = self._readers if guest is None else _readers_of(spec, PERSISTENT_GRAPH.nodes)
        marks = [time.monotonic()]
        ext = self._start_guest(run, run_id, values, spec, guest) if guest is not None else None

        def gone() -> bool:  # the guest exited before it was stopped
            return ext is not None and ext.process is not None and ext.process.poll() is not None

        unconnected = None  # a guest that never matched: its run goes and stops at once
        try:
            self._send(reset)

            def ready() -> bool:
                if not self._states(run_id, "ready", self._names):
                    return False
                if gone():  # the run goes and is stopped at once: the bag closes in order
                    return True
                got = {n: r["ready"] for n, r in self._reports[run_id].items()}
                return not unmatched(got, writers) and not unserved(got, readers)

            try:
                self._wait(ready, self.order_timeout_s, f"{name}: not every node was "
                           "ready", every=lambda: self._send(reset))
            except RunTimeout as err:
                got = {n: r["ready"] for n, r in self._reports.get(run_id, {}).items()
                       if "ready" in r}
                why = (f"readers short of writers (node: topic: (matched, writers)): "
                       f"{unmatched(got, writers)}; writers short of readers: "
                       f"{unserved(got, readers)}")
                if guest is None or not self._states(run_id, "ready", self._names):
                    raise RunProtocolError(f"{err}; {why}") from None
                unconnected = (f"did not connect to the graph within {self.order_timeout_s} s"
                               f" ({why})")
            marks.append(time.monotonic())
            self._send(RunOrder(run_id, "go"))
            stopped = {"sent": False}

            def plant_done() -> bool:
                if not stopped["sent"] and (gone() or unconnected is not None or (
                        run.stop is not None and run.stop.is_set())):
                    stopped["sent"] = True
                    self._send(RunOrder(run_id, "stop"))
                return self._states(run_id, "done", [plant])

            self._wait(plant_done, self.run_timeout_s, f"{name}: the plant did not "
                       "finish")
            marks.append(time.monotonic())
            end = RunOrder(run_id, "end")
            self._send(end)

            progress: dict[str, Any] = {"missing": None, "since": time.monotonic()}

            def drained() -> bool:
                if not self._states(run_id, "done", self._names):
                    return False
                short = self._missing(run_id, guest)
                if short != progress["missing"]:
                    progress.update(missing=short, since=time.monotonic())
                # a reliable keep-last reader that fell a whole depth behind has lost
                # messages for good: once nothing has moved for LOST_AFTER_S they count lost
                return not short or time.monotonic() - progress["since"] > LOST_AFTER_S

            self._wait(drained, self.order_timeout_s, f"{name}: messages still in "
                       "flight", every=lambda: self._send(end), every_s=END_POLL_S)
            lost = self._missing(run_id, guest)
            if lost:
                self.graph.say(f"run {run_id}: messages lost (reader: topic: count): {lost}")
            marks.append(time.monotonic())
            close = RunOrder(run_id, "close")
            self._send(close)
            self._wait(lambda: self._states(run_id, "closed", [recorder]), self.order_timeout_s,
                       f"{name}: the recorder did not close the bag",
                       every=lambda: self._send(close))
            marks.append(time.monotonic())
            # a node that died during the run without holding it up (the inactive controller,
            # or one that died as the run ended) is this run's fault, not the next one's:
            # every wait above returns before it looks, once its condition holds
            self._check_alive(f"{name}: after the bag was closed")
        finally:
            exited = None
            if ext is not None:
                if unconnected is not None:
                    exited = unconnected
                elif gone():
                    tail = " | ".join(list(ext.tail)[-5:])
                    exited = (f"exited: {ext.describe_exit()} before the end of the run; "
                              f"last output: {tail}")
                self.graph.stop(ext)
                if ext.reader is not None:
                    ext.reader.join(timeout=2.0)
        done = self._with_guest(self._done(run_id), guest)
        self.graph.say(f"run {run_id}: {self._reports.pop(run_id)[recorder]['closed'].detail}")
        extra = surplus(done)
        if extra:
            self.graph.say(f"run {run_id}: messages from outside the session: {extra}")
        wall = {k: marks[i + 1] - marks[i] for i, k in enumerate(("reset", "run", "end",
                                                                  "close"))}
        return PersistentRunResult(run_id, done[plant].outcome, done[plant].run_summary(),
                                   done, wall, run.bag_dir, lost, exited)

    def _start_guest(self, run: PersistentRun, run_id: int, values: dict[str, object],
                     spec: GraphSpec, guest: NodeDecl) -> NodeProcess:
        """Start the run's external controller, once the last one has left the graph.

        A controller that was stopped leaves DDS at once (a killed one: after its lease); the
        plant's match counts would count it until then, so the next one is started only once
        the conductor sees no writer of /voltages and no reader of /joint_states beyond ours.
        It gets the run's settings as ``heli-sil run`` gives them (docs/controller_contract.md).
        """
        ours_w, ours_r = PERSISTENT_GRAPH.writers(VOLTAGES), PERSISTENT_GRAPH.readers(JOINT_STATES)
        self._wait(lambda: self._node.count_publishers(VOLTAGES) <= ours_w
                   and self._node.count_subscribers(JOINT_STATES) <= ours_r,
                   self.order_timeout_s, f"run {run_id}: the last external controller did "
                   "not leave the graph")
        params = Path(self._tmp.name) / f"run_{run_id}.yaml"
        write_params_file(params, {"scenario_file": str(self.scenario_file), "mode": "lockstep",
                                   **values})
        assert run.controller_cmd is not None
        node = NodeProcess(guest.name, list(run.controller_cmd))
        # its /voltages has our inactive controllers as readers too (they watch it for swaps)
        self.graph.start_one(node, env={**self.graph.env,
                                        **external_controller_env(spec, guest, params)})
        return node

    def _missing(self, run_id: int, guest: NodeDecl | None) -> dict[str, dict[str, int]]:
        """What readers still miss (``missing``), the guest's /voltages counted too.

        An external controller matches the plant and the recorder before it sends (the
        contract), not our inactive controllers, which only watch /voltages for a swap such a
        run cannot have: what they miss of it is not counted.
        """
        short = missing(self._with_guest(self._done(run_id), guest))
        if guest is None:
            return short
        ours = {c.name for c in PERSISTENT_GRAPH.controllers()}
        return {n: rest for n, topics in short.items()
                if (rest := {t: k for t, k in topics.items()
                             if not (n in ours and t == VOLTAGES)})}

    @staticmethod
    def _with_guest(done: dict[str, RunStatus], guest: NodeDecl | None
                    ) -> dict[str, RunStatus]:
        """The done reports, with one for the external controller if the run had one.

        It sends no reports; the plant reads every /voltages, so what the plant received
        beyond what our nodes published is what it published: the recorder and our
        controllers must have received as many (``missing``).
        """
        if guest is None or PLANT.name not in done:
            return done
        ours = sum(r.published.get(VOLTAGES, 0) for r in done.values())
        sent = done[PLANT.name].received.get(VOLTAGES, 0) - ours
        return {**done, guest.name: RunStatus(guest.name, done[PLANT.name].run_id, "done",
                                              published={VOLTAGES: max(0, sent)})}

    def close(self) -> None:
        """Stop the processes (the recorder last), shut the conductor down."""
        if self._context is not None:
            import rclpy
            self._executor.shutdown()
            self._node.destroy_node()
            rclpy.try_shutdown(context=self._context)
            self._context = None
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
