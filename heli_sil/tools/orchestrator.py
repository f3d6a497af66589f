"""Starts, watches and stops one graph run (ROS launch is not on PyPI): ``run_graph``.

Each run gets a ROS domain of its own (tools.leases: a free one is claimed with a lock file
unless given) and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; its parameters derive from the
request (contract.run_params); its processes are supervised by a Graph (tools.supervise). Node
output is echoed prefixed with the node's name. What the run does next it learns from data,
never from the nodes' output: the plant's RunSummary, in the file it writes once its last
sample is done (contract.run_summary), says the run is over; the processes' exits say who
died; the plant's /diagnostics say that commands stopped or that the body rests, read by a
PlantWatch (heli_sil.ros.plant_watch) that joins the domain only when that is needed. The
nodes are stopped in the graph's order; the recorder last, so it drains what the others
published.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import IO, TYPE_CHECKING

from heli_sil.contract.graph import PLANT, RECORDER, REFERENCE_NODE, GraphSpec, NodeDecl
from heli_sil.contract.run_params import (
    MIN_SUBSCRIBERS_ENV,
    RunRequest,
    derived_settings,
    external_controller_env,
    graph_spec,
    node_parameters,
    run_info,
    write_params_file,
)
from heli_sil.contract.run_summary import (
    SUMMARY_FILE_ENV,
    RunSummary,
    not_started_file,
    read_summary_file,
)
from heli_sil.process import ask_realtime_priority
from heli_sil.ros.dds import graph_env
from heli_sil.tools.accounting import CpuWindow
from heli_sil.tools.hosts import controller_host_line, rtps_ports
from heli_sil.tools.leases import DomainInUse, DomainLease
from heli_sil.tools.supervise import Graph, Interrupt, NodeProcess, supervising

if TYPE_CHECKING:  # made only when needed, in _GraphRun.watching (rclpy)
    from heli_sil.ros.plant_watch import PlantWatch

# what callers import from here: the run's request and parameters are contract.run_params',
# the domain's lease tools.leases'
__all__ = ["MIN_SUBSCRIBERS_ENV", "DomainInUse", "DomainLease", "Ending", "GraphOutcome",
           "Refusal", "RunRequest", "derived_settings", "external_controller_env", "graph_spec",
           "node_parameters", "run_graph", "run_graph_result", "run_info", "write_params_file"]

REMOTE_STARTUP_TIMEOUT_S = 600.0  # --remote-controller: the plant waits this long for it
# a remote controller: this long (wall s) with no command after the plant's timeout, and the
# link counts as lost (one late command on a real network resumes well before)
LINK_LOST_AFTER_S = 2.0


@dataclass(frozen=True)
class Refusal:
    """A node that died before the run began, and why.

    ``said``: its last line, shown as the run's reason (nothing acts on its text);
    ``exit_code`` 2: a configuration it refused.
    """

    node: str
    said: str
    exit_code: int


@dataclass(frozen=True)
class GraphOutcome:
    """How a graph run ended: its exit code, the plant's RunSummary, each node's CPU.

    ``summary`` is None when none came; ``node_cpu_us``: CPU us per sample over the run
    (tools.accounting.CpuWindow), what the benchmarks read.
    """

    code: int
    summary: RunSummary | None
    node_cpu_us: dict[str, float] = field(default_factory=dict)
    refused: Refusal | None = None  # a node that died before the run began


def run_graph(req: RunRequest, out: IO[str] = sys.stdout,
              stop: threading.Event | None = None) -> int:
    """Run the graph to the end of the scenario; 0 when every node ended well.

    Ctrl-C (in the main thread) or ``stop`` (from any thread) stops the graph cleanly: 130.
    """
    return run_graph_result(req, out, stop).code


class Ending(Enum):
    """What ended the watch of a graph run."""

    SUMMARY = "the plant's run summary"  # the run is over: the recorder drains first
    NODE_DIED = "a node died"  # or the plant exited with a fault
    PLANT_EXITED = "the plant exited"  # with 0, its summary not (yet) read
    LINK_LOST = "the remote controller's link is lost"
    INTERRUPTED = "interrupted"  # a signal, or the caller's stop event


@dataclass
class _GraphRun:
    """One graph run's processes and what the orchestrator has learnt of it."""

    req: RunRequest
    lease: DomainLease
    env: dict[str, str]
    spec: GraphSpec
    here: list[NodeDecl]  # the nodes this host runs (not a remote controller)
    graph: Graph
    summary_file: Path
    failed: NodeProcess | None = None
    summary: RunSummary | None = None
    node_cpu: dict[str, float] = field(default_factory=dict)
    watch: PlantWatch | None = None

    @property
    def plant(self) -> NodeProcess:
        """The plant's process (a graph always has one here)."""
        return self.graph.find(PLANT.name)

    def watching(self) -> PlantWatch:
        """The PlantWatch, joining the domain the first time it is needed."""
        if self.watch is None:
            from heli_sil.ros.plant_watch import PlantWatch  # defers rclpy
            self.watch = PlantWatch(self.lease.domain_id, self.env)
        return self.watch


def run_graph_result(req: RunRequest, out: IO[str] = sys.stdout,
                     stop: threading.Event | None = None, measure_cpu: bool = False
                     ) -> GraphOutcome:
    """``run_graph``, with the plant's RunSummary as data (what the benchmarks read).

    ``measure_cpu``: each node's CPU per sample too, which needs a PlantWatch (a participant
    of ours in the graph's domain) from the start; otherwise one joins only when it is
    needed: a remote controller's link, or waiting for the body to rest after a death.
    """
    lease = DomainLease(req.domain_id)
    with tempfile.TemporaryDirectory(prefix="heli-sil-") as tmp:
        run = _prepare(req, out, lease, Path(tmp))
        try:
            with supervising(run.graph.nodes) as interrupted:
                run.graph.start()
                if measure_cpu or req.remote_controller:
                    run.watching()
                ending = _watch(run, interrupted, stop)
                refused = _after(run, ending, interrupted)
                if ending is Ending.SUMMARY and not interrupted:  # while every writer is up
                    run.graph.stop(run.graph.find(RECORDER.name))
                run.graph.stop_all([d.name for d in run.spec.stop_order() if d in run.here])
        finally:
            if run.watch is not None:
                run.watch.close()
            run.graph.close()
            lease.release()
        ok = run.graph.report()
        summary = run.summary or read_summary_file(run.summary_file)  # a plant that ended
        if interrupted:
            return GraphOutcome(interrupted.exit_code, summary, run.node_cpu)
        bad = run.failed is not None or ending is Ending.LINK_LOST or not ok
        return GraphOutcome(1 if bad else 0, summary, run.node_cpu, refused)


def _prepare(req: RunRequest, out: IO[str], lease: DomainLease, tmp: Path) -> _GraphRun:
    """The run's parameters file, environment and processes (not started yet)."""
    env = graph_env(dict(os.environ), lease.domain_id, remote=req.remote_controller)
    bindir = Path(sys.executable).parent
    params = tmp / "params.yaml"
    summary_file = tmp / "run_summary.json"  # the plant writes it (contract.run_summary)
    env[SUMMARY_FILE_ENV] = str(summary_file)
    if req.plant_cmd is None:  # our plant removes it when the graph is ready
        not_started_file(summary_file).write_text("", encoding="utf-8")
    spec = graph_spec(req)
    values, per_node = node_parameters(req, spec)
    if req.remote_controller and "startup_timeout_s" not in req.overrides:
        # a person starts the controller on the other host: give them time
        per_node[PLANT.name]["startup_timeout_s"] = REMOTE_STARTUP_TIMEOUT_S
        per_node[RECORDER.name]["publisher_wait_s"] = REMOTE_STARTUP_TIMEOUT_S
    write_params_file(params, values, per_node)
    ros_args = ["--ros-args", "--params-file", str(params)]
    if req.controller_cmd is not None:
        env.update(external_controller_env(spec, spec.controllers()[0], params))
    here = [d for d in spec.start_order()
            if not (req.remote_controller and d in spec.controllers())]
    nodes = [NodeProcess(d.name, _argv(d, req, bindir, ros_args)) for d in here]
    graph = Graph(nodes, env, out, lease)
    graph.say(f"domain {lease.domain_id}; bag {req.bag_dir}; controller {req.controller}; "
              f"mode {req.mode}; seed {req.seed}")
    if req.mode == "realtime":
        graph.say(ask_realtime_priority(env))  # before the nodes start: they take it
    if req.remote_controller:
        low, high = rtps_ports(lease.domain_id)
        graph.say(f"the controller runs on another host; discovery "
                  f"{env['ROS_AUTOMATIC_DISCOVERY_RANGE']}, static peers "
                  f"{env.get('ROS_STATIC_PEERS') or 'none'}, UDP ports {low}-{high}; "
                  f"start it there with: {controller_host_line(req, env)}")
    return _GraphRun(req, lease, env, spec, here, graph, summary_file)


def _watch(run: _GraphRun, interrupted: Interrupt, stop: threading.Event | None) -> Ending:
    """Until the run ends: its summary, a death, a lost link or a stop (data, not output)."""
    plant, nodes = run.plant, run.graph.nodes
    assert plant.process is not None
    silent_since: float | None = None
    cpu = CpuWindow()
    while not interrupted:
        if stop is not None and stop.is_set():
            interrupted.request()
            break
        if run.watch is not None and not cpu.open and run.watch.states:  # first samples
            cpu.start(run.watch.states, _pids(nodes))
        if (summary := read_summary_file(run.summary_file)) is not None:
            run.summary, run.node_cpu = summary, cpu.end(summary.states, _pids(nodes))
            return Ending.SUMMARY
        if plant.process.poll() is not None:
            if plant.process.returncode == 0:
                return Ending.PLANT_EXITED
            run.failed = plant  # a fault, or killed: name it
            return Ending.NODE_DIED
        dead = [n for n in nodes if n is not plant and n.process is not None
                and n.process.poll() is not None]
        if dead:
            run.failed = dead[0]
            return Ending.NODE_DIED
        if run.req.remote_controller and run.watching().timed_out:
            # no process of ours died: are the commands still not coming?
            silent_since = silent_since or time.monotonic()
            if time.monotonic() - silent_since > LINK_LOST_AFTER_S:
                return Ending.LINK_LOST
        elif run.req.remote_controller:
            silent_since = None
        if run.watch is not None:
            run.watch.spin(0.05)
        else:
            time.sleep(0.05)
    return Ending.INTERRUPTED


def _after(run: _GraphRun, ending: Ending, interrupted: Interrupt) -> Refusal | None:
    """What the ending needs before the graph stops: the body landed, the death named.

    Returns the Refusal of a node that died before the run began.
    """
    graph, failed, req = run.graph, run.failed, run.req
    if ending is Ending.LINK_LOST:
        at = run.watching().timed_out_at_s
        graph.say(f"no commands from {req.controller} on the other host: command "
                  f"timeout{'' if at is None else f' at t = {at:.2f} s'}, 0 V "
                  "applied; the link to it is down, or it stopped")
        _settle(graph, run.plant, run.watching(), req.failure_settle_timeout_s,
                lambda: bool(interrupted))
    if failed is not None and not_started_file(run.summary_file).exists():
        # before the plant's first state: the body never moved, nothing to land
        last = next((ln for ln in reversed(failed.tail) if ln.strip()), "")
        assert failed.process is not None and failed.process.returncode is not None
        graph.say(f"{failed.name} died before the run began "
                  f"({failed.describe_exit()}): stopping the graph")
        return Refusal(failed.name, last.strip(), int(failed.process.returncode))
    if failed is not None:
        graph.say(f"{failed.name} died ({failed.describe_exit()}); last output:")
        for line in list(failed.tail)[-5:]:
            graph.say(f"  {line}")
        if failed.name == REFERENCE_NODE.name:
            # no reference to follow: the controllers go, so that the plant's timeout turns
            # the motors off and the body lands now, not when the horizon the controllers
            # hold runs out
            for c in run.spec.controllers():
                if c in run.here:  # a remote one lands the body when its horizon ends
                    graph.stop(graph.find(c.name))
        if failed.name not in (RECORDER.name, PLANT.name):
            _settle(graph, run.plant, run.watching(), req.failure_settle_timeout_s,
                    lambda: bool(interrupted))
    elif interrupted.received is not None:
        graph.say(f"interrupted ({interrupted.received.name}): stopping the graph")
    return None


def _argv(d: NodeDecl, req: RunRequest, bindir: Path, ros_args: list[str]) -> list[str]:
    """How node ``d`` is started: the user's controller or driver as given, ours by script."""
    if d.executable is None:  # the external controller's declaration
        assert req.controller_cmd is not None
        return list(req.controller_cmd)
    if d is PLANT and req.plant_cmd is not None:
        return [*req.plant_cmd, *ros_args]
    return [str(bindir / d.executable), *ros_args]


def _pids(nodes: list[NodeProcess]) -> dict[str, int]:
    return {n.name: n.process.pid for n in nodes if n.process is not None}


def _settle(graph: Graph, plant: NodeProcess, watch: PlantWatch, timeout_s: float,
            interrupted: Callable[[], bool] = lambda: False) -> None:
    """After a death: keep the plant (and the recorder) running until the body rests.

    Without commands the plant applies 0 V and the body-heavy rig falls onto its table; the
    bag then ends in the safe state, not in mid-air. ``watch`` (a PlantWatch) says when the
    plant has published that state. Bounded by ``timeout_s``.
    """
    assert plant.process is not None
    graph.say("waiting for the plant to bring the body to rest on its table (motors off)")
    deadline = time.monotonic() + timeout_s
    while not watch.resting and plant.process.poll() is None and not interrupted():
        if time.monotonic() > deadline:
            graph.say(f"the body did not come to rest within {timeout_s} s; stopping anyway")
            return
        watch.spin(0.05)
    if watch.resting:
        graph.say("the body rests on its table; stopping the graph")

