"""Benchmarks (never tests): measured as ratios within one run on this machine.

``heli-sil bench lockstep``: the full lockstep graph's simulated seconds per wall second, and
the plain two-process DDS ping-pong rate (same executor, QoS and message type: the transport
bound of any lockstep loop), and their ratio in steps per round trip; each node's CPU per
sample. ``bench realtime``: the real-time graph's CPU in steady state, in cores.
``bench montecarlo``: the in-process Monte Carlo against a per-run solve_ivp loop; a graph
that stays up: its per-run overhead and the throughput of J of them. ``bench soak``: a long
real-time run's missed samples, jitter and each node's RSS.

Benchmarks only: the solve_ivp baseline they time against is the core's
(``heli_core.scipy_baseline``), the /proc CPU and RSS readings are ``heli_sil.tools.accounting``.
"""

from __future__ import annotations

import io
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from heli_core.law import law_names
from heli_core.scenario import LoadedScenario, load_scenario
from heli_core.scipy_baseline import solve_ivp_run
from heli_core.seeding import run_seeds
from heli_sil.contract.graph import (
    CLOCK,
    CONTROLLERS,
    JOINT_STATES,
    NN_VOLTAGES,
    PLANT,
    RECORDER,
    REFERENCE_NODE,
    VOLTAGES,
    GraphSpec,
)
from heli_sil.contract.run_protocol import Outcome
from heli_sil.contract.run_summary import RunSummary
from heli_sil.evaluation.analysis import read_trajectory
from heli_sil.evaluation.montecarlo import run_montecarlo, settings_for
from heli_sil.ros.dds import graph_env
from heli_sil.tools.accounting import (
    child_rss_mb,
    machine_cpu_s,
    machine_line,
    own_cpu_s,
    proc_cpu_s,
)
from heli_sil.tools.engines import GraphPool
from heli_sil.tools.inprocess import InProcessPool
from heli_sil.tools.orchestrator import (
    DomainLease,
    GraphOutcome,
    RunRequest,
    run_graph_result,
    run_info,
)
from heli_sil.tools.persistent_graph import PersistentGraph, PersistentRun


def pingpong(round_trips: int, domain_id: int, paced_hz: float = 0.0
             ) -> tuple[float, float, float]:
    """A ping-pong between this process and an echo: (round trips/s, median ms, cores).

    Back to back (``paced_hz`` 0): the transport bound of any lockstep loop. Paced at
    ``paced_hz``: what one message each way per sample costs the two processes, in cores
    (their CPU over the round trips' wall time), the floor under a real-time graph's CPU.
    """
    from heli_sil.ros.ping_pong import Pinger  # defers rclpy (the ping-pong only)

    env = graph_env(dict(os.environ), domain_id)  # the graph's DDS settings
    echo = subprocess.Popen([sys.executable, "-m", "heli_sil.ros.ping_pong"], env=env)
    try:
        with Pinger(domain_id) as ping:
            ping.wait_matched(30.0)
            ping.warm_up()
            rtts = []
            cpu0_s, wall0_s = proc_cpu_s(os.getpid()) + proc_cpu_s(echo.pid), time.monotonic()
            for i in range(round_trips):
                if paced_hz > 0:  # wait for the period, spinning as a node does
                    ping.idle_until(wall0_s + i / paced_hz)
                rtts.append(ping.round_trip())
            cores = ((proc_cpu_s(os.getpid()) + proc_cpu_s(echo.pid) - cpu0_s)
                     / (time.monotonic() - wall0_s))
        return round_trips / sum(rtts), float(np.median(rtts)) * 1e3, cores
    finally:
        echo.send_signal(signal.SIGINT)
        echo.wait(timeout=10)


def free_domain() -> int:
    """A ROS domain no other graph of this machine holds (taken and given back at once)."""
    lease = DomainLease()
    domain = lease.domain_id
    lease.release()
    return domain


def graph_run(controller: str, mode: str, duration_s: float, domain_id: int | None = None
              ) -> tuple[str, GraphOutcome]:
    """One graph run of the paper scenario: its output, and how it went (GraphOutcome).

    The outcome is data: the plant's RunSummary, each node's CPU per sample.

    RuntimeError if it failed, or if no summary came.
    """
    loaded = load_scenario()
    with tempfile.TemporaryDirectory(prefix="heli-sil-bench-") as tmp:
        out = io.StringIO()
        req = RunRequest(controller=controller, mode=mode, seed=0, scenario_file=loaded.path,
                         bag_dir=Path(tmp) / "bag", duration_s=duration_s, domain_id=domain_id,
                         run_info=run_info(loaded, 0, controller=controller, mode=mode))
        result = run_graph_result(req, out=out, measure_cpu=True)
        text = out.getvalue()
    if result.code != 0:
        raise RuntimeError(f"the graph run failed:\n{text}")
    if result.summary is None:
        raise RuntimeError(f"the plant sent no run summary:\n{text}")
    return text, result


def cpu_table(runs: dict[str, dict[str, float]]) -> str:
    """Per node and run, CPU us per sample (start-up excluded)."""
    nodes = sorted({n for r in runs.values() for n in r})
    lines = ["CPU per sample (us, each node's own process from /proc, from the plant's first "
             "status to its run summary):",
             f"  {'node':<18}" + "".join(f"{name:>14}" for name in runs)]
    def cell(us: float | None) -> str:  # a node not in that run, or without samples: "-"
        return f"{'-':>14}" if us is None or math.isnan(us) else f"{us:>14.1f}"
    for n in nodes:
        lines.append(f"  {n:<18}" + "".join(cell(r.get(n)) for r in runs.values()))
    lines.append(f"  {'whole graph':<18}" + "".join(
        cell(sum(v for v in r.values() if not math.isnan(v))) for r in runs.values()))
    lines.append("  (-: the node is not in that run, or handled no samples)")
    return "\n".join(lines)


def bench_lockstep(duration_s: float, round_trips: int) -> str:
    """Ping-pong rate and the lockstep graph's steady rate (NNPD and PID), in one run."""
    rate, median_ms, _ = pingpong(round_trips, free_domain())
    lines = [f"ping-pong (2 processes, reliable, EventsExecutor): {rate:.0f} round trips/s, "
             f"median {median_ms:.3f} ms"]
    cpus = {}
    for controller in ("nnpd", "pid"):
        text, result = graph_run(controller, "lockstep", duration_s)
        summary = result.summary
        assert summary is not None  # graph_run said so
        if summary.steady_rate is None:
            raise RuntimeError(f"no steady rate in the run's summary:\n{text}")
        steady = summary.steady_rate
        lines.append(f"lockstep graph, {controller.upper()}, {duration_s:g} s simulated: "
                     f"{steady:.0f} samples/s in steady state = {steady / 100:.1f}x real time; "
                     f"ratio to the ping-pong rate {steady / rate:.2f}")
        cpus[f"lockstep {controller}"] = result.node_cpu_us
    return "\n".join(lines + [cpu_table(cpus)])


def bench_realtime(duration_s: float, controller: str = "nnpd") -> str:
    """A real-time run at 100 Hz: the whole graph's CPU in steady state, in cores.

    Each node's process CPU time is read from /proc over the run (tools.accounting.CpuWindow:
    start-up and shutdown left out); their sum per sample, times the sample rate, is the share
    of one core the graph needs to keep up with the rig.
    """
    _, result = graph_run(controller, "realtime", duration_s)
    summary, cpu = result.summary, result.node_cpu_us
    assert summary is not None  # graph_run said so
    rate_hz = 1.0 / load_scenario().scenario.sample_time_s
    per_sample_us = sum(cpu.values())
    cores = per_sample_us * 1e-6 * rate_hz
    jitter = summary.jitter
    lines = [f"real time at {rate_hz:g} Hz, {controller.upper()}, {duration_s:g} s: the whole "
             f"graph uses {cores:.3f} of a core in steady state ({per_sample_us:.0f} us of CPU "
             f"per sample across its processes; the floor of a process per node is below)"]
    if jitter is not None:
        lines.append(f"loop period jitter: p50 {jitter.p50_ms:.3f} ms, p99 {jitter.p99_ms:.3f} "
                     f"ms, max {jitter.max_ms:.3f} ms")
    lines += realtime_floor(controller, rate_hz, cores)
    return "\n".join(lines + [cpu_table({f"realtime {controller}": cpu})])


def per_sample_messages(controller: str) -> tuple[int, int, int]:
    """(publishes, deliveries, processes) per sample of the paper graph with ``controller``.

    Per sample: the plant's state and clock, the controller's command (and the NNPD's NN
    part). A delivery is one subscription taking one message (a controller takes its own
    commands: it watches who answered, for a bumpless swap).
    """
    spec = GraphSpec((PLANT, REFERENCE_NODE, CONTROLLERS[controller], RECORDER))
    topics = [t for t in (JOINT_STATES, CLOCK, VOLTAGES, NN_VOLTAGES) if spec.writers(t)]
    return len(topics), sum(spec.sample_readers(t) for t in topics), len(spec.nodes)


def realtime_floor(controller: str, rate_hz: float, graph_cores: float,
                   round_trips: int = 1000) -> list[str]:
    """What rclpy and Fast DDS alone cost at the graph's rate: a paced ping-pong, in cores.

    Two processes, one message each way per sample (2 publishes, 2 deliveries): the least any
    two-node loop at ``rate_hz`` costs. The graph's own publishes and deliveries per sample
    say how far above that floor its message pattern alone puts it.
    """
    _, _, floor = pingpong(round_trips, free_domain(), paced_hz=rate_hz)
    publishes, deliveries, processes = per_sample_messages(controller)
    return [f"floor: a ping-pong of two rclpy processes at {rate_hz:g} Hz (2 publishes, 2 "
            f"deliveries per sample) uses {floor:.3f} of a core; the graph ({publishes} "
            f"publishes, {deliveries} deliveries per sample, {processes} processes) uses "
            f"{graph_cores / floor:.1f}x that"]


def session_overhead(loaded: LoadedScenario, tmp: Path) -> dict[str, float]:
    """One full-length NNPD run in a graph that stays up: its wall times (s) by phase.

    A short run first, so the graph's matching is not counted; then ``run`` is the stepping
    of the whole scenario, and reset, end, close and the bag's analysis are the overhead.
    """
    with (tmp / "session.log").open("w") as log, PersistentGraph(loaded.path, out=log) as g:
        g.run(PersistentRun("nnpd", 1, tmp / "warm_up", duration_s=1.0))
        result = g.run(PersistentRun("nnpd", 2, tmp / "full"))
    if result.outcome is not Outcome.COMPLETE:
        raise RuntimeError(f"the session run ended with a {result.outcome}: "
                           f"{result.summary.line()}")
    start = time.perf_counter()
    read_trajectory(result.bag_dir, commands=False).mae_deg()  # as bag_row does
    t = result.wall_s
    return {"reset": t.reset_s, "run": t.run_s, "end": t.end_s, "close": t.close_s,
            "analysis": time.perf_counter() - start}


def bench_montecarlo(runs: int, baseline_runs: int, graph_runs: int, jobs: int) -> str:
    """In-process Monte Carlo vs a per-run solve_ivp loop; graphs that stay up.

    Through the graph: a full-length run's per-run overhead (reset, end, close, analysis) as
    a share of its stepping, and the throughput of ``jobs`` graphs next to ``jobs`` times one
    graph's lockstep rate.
    """
    loaded = load_scenario()
    with tempfile.TemporaryDirectory(prefix="heli-sil-bench-") as tmp_dir:
        tmp = Path(tmp_dir)
        start = time.perf_counter()
        run_montecarlo(settings_for(None, runs, ("pid", "nnpd"), 0, False), tmp / "mc",
                       InProcessPool(jobs), progress=False)
        mc_s = time.perf_counter() - start
        seeds = run_seeds(0, baseline_runs)
        start = time.perf_counter()
        for kind in law_names():
            for seed in seeds:
                solve_ivp_run(loaded, kind, seed)
        per_run_s = (time.perf_counter() - start) / (2 * baseline_runs)
        baseline_s = per_run_s * 2 * runs
        phases = session_overhead(loaded, tmp)
        pool = GraphPool(jobs)
        run_montecarlo(settings_for(None, graph_runs, ("pid", "nnpd"), 0, True),
                       tmp / "graph", pool, progress=False)
        stats = pool.stats
    overhead_s = phases["reset"] + phases["end"] + phases["close"] + phases["analysis"]
    duration_s = loaded.scenario.duration_s
    single_per_minute = 60.0 / phases["run"]
    per_minute = 2 * graph_runs / stats["runs_s"] * 60
    lines = [
        f"in-process Monte Carlo, {runs} runs x 2 controllers, {jobs} workers: {mc_s:.1f} s",
        f"solve_ivp loop (RK45, rtol 1e-8, per sample), measured on {2 * baseline_runs} runs: "
        f"{per_run_s:.2f} s per run -> {baseline_s:.0f} s for {2 * runs} runs",
        f"speed-up of the in-process Monte Carlo over the solve_ivp loop: "
        f"{baseline_s / mc_s:.0f}x (goal >= 100x)",
        f"graph that stays up, one {duration_s:g} s NNPD run: stepping {phases['run']:.2f} s; "
        f"per-run overhead {overhead_s * 1e3:.0f} ms (reset {phases['reset'] * 1e3:.0f}, end "
        f"{phases['end'] * 1e3:.0f}, bag close {phases['close'] * 1e3:.0f}, analysis "
        f"{phases['analysis'] * 1e3:.0f} ms) = {overhead_s / phases['run'] * 100:.1f} % of the "
        "run (goal <= 5 %)",
        f"through {jobs} graphs that stay up, {2 * graph_runs} runs: {per_minute:.1f} runs/min "
        f"after their start-up ({stats['graphs_up_s']:.1f} s, once); {jobs} x one graph's "
        f"lockstep rate: {jobs * single_per_minute:.1f} runs/min; ratio "
        f"{per_minute / (jobs * single_per_minute):.2f}",
        f"-> {2 * runs} runs through the graph: {2 * runs / per_minute:.0f} min"]
    return "\n".join(lines)


def soak_figures(summary: RunSummary) -> dict[str, float]:
    """Missing and late samples, jitter and overruns from a real-time run's RunSummary."""
    j = summary.jitter
    if j is None:
        raise RuntimeError(f"no loop jitter in the run's summary (not a real-time run?): "
                           f"{summary.line()}")
    return {"missing": summary.missing, "late": summary.late,
            "timeout_samples": summary.timeout_samples, "p50_ms": j.p50_ms,
            "p99_ms": j.p99_ms, "max_ms": j.max_ms, "overruns": j.overruns}


def bench_soak(minutes: float, controller: str = "nnpd", warm_up_s: float = 10.0) -> str:
    """A real-time run of ``minutes``: missing and late samples, jitter, each node's RSS.

    RSS is read from /proc at ``warm_up_s`` into the run (start-up done: imports, kernels,
    the reference's horizon) and again just before its end. Goal on an idle machine, 30 min:
    0 missing, jitter p99 < 1 ms, RSS growth < 10 MB per node.
    """
    duration_s = minutes * 60.0
    result: dict[str, Any] = {}

    def run() -> None:
        try:
            _, outcome = graph_run(controller, "realtime", duration_s)
            result["summary"] = outcome.summary
        except BaseException as err:  # reported by the caller's thread
            result["error"] = err

    thread = threading.Thread(target=run, daemon=True)
    start = time.monotonic()
    busy0_s, steal0_s, ours0_s = *machine_cpu_s(), own_cpu_s()
    thread.start()
    first: dict[str, float] = {}
    last: dict[str, float] = {}
    while thread.is_alive():
        thread.join(timeout=1.0)
        elapsed = time.monotonic() - start
        if not first and elapsed >= warm_up_s:
            first = child_rss_mb()
        if first:  # each node's newest reading while it runs (they stop one by one)
            last.update(child_rss_mb())
    busy1_s, steal1_s = machine_cpu_s()
    machine = machine_line(busy1_s - busy0_s, steal1_s - steal0_s, own_cpu_s() - ours0_s,
                           time.monotonic() - start)
    if "error" in result:
        raise result["error"]
    f = soak_figures(result["summary"])
    lines = [f"soak: {minutes:g} min in real time, {controller.upper()}: {f['missing']:.0f} "
             f"missing, {f['late']:.0f} late, {f['timeout_samples']:.0f} samples at 0 V; loop "
             f"jitter p50 {f['p50_ms']:.3f} ms, p99 {f['p99_ms']:.3f} ms, max {f['max_ms']:.3f} "
             f"ms; {f['overruns']:.0f} overruns (goal: 0 missing, p99 < 1 ms)", machine,
             f"RSS per node (MB) at {warm_up_s:g} s and at the end (goal: growth < 10 MB):"]
    for name in sorted(first):
        end = last.get(name, float("nan"))
        lines.append(f"  {name:<24} {first[name]:8.1f} {end:8.1f}  {end - first[name]:+7.1f}")
    return "\n".join(lines)
