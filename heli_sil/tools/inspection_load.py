"""A machine busy beside a real-time run: inspection tools on its domain and busy loops.

What a user runs while watching a run on a 2-core machine (issue 38): ``heli-sil topic echo
/joint_states``, ``topic hz /joint_states`` and ``diagnostics`` on the run's domain, and
``busy_loops`` processes that each want a whole core (someone else's work). Used by ``heli-sil
bench realtime --load`` and by the test that a real-time run beside them loses no command.

The inspection tools lower their own priority (heli_sil.process.yield_to_the_graph), at their
default niceness whatever the caller's environment says; the busy loops do not: they stand
for work that is not ours to tame.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from types import TracebackType
from typing import IO

import psutil

from heli_core.config import ConfigError
from heli_sil.contract.run_summary import RunSummary
from heli_sil.process import INSPECTION_NICE_ENV
from heli_sil.tools.bench import cpu_table, free_domain, graph_run
from heli_sil.tools.orchestrator import GraphOutcome

# what the user runs beside the run: argv after `heli-sil`, on the run's domain
INSPECTION_COMMANDS: tuple[tuple[str, ...], ...] = (
    ("topic", "echo", "/joint_states"),
    ("topic", "hz", "/joint_states"),
    ("diagnostics",),
)
BUSY_LOOP = "while True: pass"
STOP_WAIT_S = 5.0  # TERM, then this long before KILL
LOAD_FROM_S = 10.0  # the load starts this long (wall) after the run: into its steady state


@dataclass
class InspectionLoad:
    """Start the inspection tools on ``domain_id`` and ``busy_loops`` busy loops; stop them.

    A context manager: entering starts them all, leaving stops them (TERM, then KILL after
    STOP_WAIT_S) and keeps their CPU time in ``cpu_s`` (psutil: user + system, by command).
    """

    domain_id: int
    busy_loops: int = 1
    processes: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    cpu_s: dict[str, float] = field(default_factory=dict)
    hz_rates_hz: list[float] = field(default_factory=list)  # what `topic hz` printed
    _hz_out: IO[bytes] | None = None

    def __enter__(self) -> InspectionLoad:
        cli = [sys.executable, "-m", "heli_sil.tools.cli"]
        env = {k: v for k, v in os.environ.items() if k != INSPECTION_NICE_ENV}
        self._hz_out = tempfile.TemporaryFile()
        for argv in INSPECTION_COMMANDS:
            out = self._hz_out if argv[:2] == ("topic", "hz") else subprocess.DEVNULL
            self.processes[" ".join(argv)] = subprocess.Popen(
                [*cli, *argv, "--domain-id", str(self.domain_id)], env=env, stdout=out,
                stderr=subprocess.DEVNULL, start_new_session=True)
        for i in range(self.busy_loops):
            self.processes[f"busy loop {i + 1}"] = subprocess.Popen(
                [sys.executable, "-c", BUSY_LOOP], start_new_session=True)
        return self

    def cpu_now(self) -> dict[str, float]:
        """Each load process's CPU time so far (s); a gone one keeps its last reading."""
        for name, proc in self.processes.items():
            try:  # a tool works in a child of its own (heli_sil.process.yield_to_the_graph)
                top = psutil.Process(proc.pid)
                cpu = [p.cpu_times() for p in (top, *top.children(recursive=True))]
            except psutil.Error:  # exited (an inspection tool that found nothing)
                continue
            self.cpu_s[name] = sum(t.user + t.system for t in cpu)
        return dict(self.cpu_s)

    def exited(self) -> dict[str, int]:
        """The inspection tools that have ended, with their exit codes (none should)."""
        return {name: code for name, proc in self.processes.items()
                if (code := proc.poll()) is not None}

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.cpu_now()
        alive = []
        for proc in self.processes.values():
            try:
                alive.append(psutil.Process(proc.pid))
                proc.terminate()
            except (psutil.Error, ProcessLookupError):
                pass
        _, left = psutil.wait_procs(alive, timeout=STOP_WAIT_S)
        for p in left:
            p.kill()
        for proc in self.processes.values():
            proc.wait()
        if self._hz_out is not None:  # its lines "average rate: 100.012" (ros2 topic hz's)
            self._hz_out.seek(0)
            self.hz_rates_hz = [float(line.split(":")[1]) for line in
                                self._hz_out.read().decode(errors="replace").splitlines()
                                if line.startswith("average rate:")]
            self._hz_out.close()


@dataclass(frozen=True)
class LoadedRun:
    """A real-time run beside an InspectionLoad: how it went, and what the load used."""

    outcome: GraphOutcome
    summary: RunSummary
    load_cpu_s: dict[str, float]  # by load process, over the run
    tools_exited: dict[str, int]  # inspection tools that ended before the run (none should)
    hz_rates_hz: list[float]  # `topic hz /joint_states`, once a second: the tools saw the run
    output: str  # the run's own output, for a reader


def run_beside_load(controller: str, duration_s: float, busy_loops: int = 1,
                    load_from_s: float = LOAD_FROM_S) -> LoadedRun:
    """A real-time run of the paper scenario with the load started ``load_from_s`` into it.

    The load joins a running graph, as a user who opens a terminal to look does (started with
    the graph, the tools' discovery would be done before the run's first sample).
    RuntimeError if the run failed or sent no summary; ConfigError if the run would end
    before the load has been beside it for 10 s.
    """
    if duration_s < load_from_s + 10.0:
        raise ConfigError(f"a run beside the load must last at least {load_from_s + 10:g} s (the "
                         f"load starts {load_from_s:g} s into it), got {duration_s:g} s")
    domain = free_domain()  # the run's, known before it starts: the tools go there
    result: dict[str, tuple[str, GraphOutcome] | BaseException] = {}

    def run() -> None:
        try:
            result["run"] = graph_run(controller, "realtime", duration_s, domain)
        except BaseException as err:  # raised below, in the caller's thread
            result["run"] = err
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(timeout=load_from_s)
    with InspectionLoad(domain, busy_loops) as load:
        while thread.is_alive():
            thread.join(timeout=0.5)
            load.cpu_now()  # a tool that ends early keeps its last reading
        exited = load.exited()
    if isinstance(result["run"], BaseException):
        raise result["run"]  # graph_run's RuntimeError: the run failed, or sent no summary
    text, outcome = result["run"]
    assert outcome.summary is not None  # graph_run said so
    return LoadedRun(outcome, outcome.summary, dict(load.cpu_s), exited, load.hz_rates_hz,
                     text)


def bench_realtime_loaded(duration_s: float, busy_loops: int = 1,
                          controller: str = "nnpd") -> tuple[str, bool]:
    """A real-time run beside inspection tools and busy loops: its command timeouts.

    Also its missing samples and jitter, and what the load used; True if any sample got 0 V.
    """
    run = run_beside_load(controller, duration_s, busy_loops)
    s, j = run.summary, run.summary.jitter
    said = [line.split("] ", 1)[-1] for line in run.output.splitlines() if "real time:" in line]
    lines = [f"real time beside inspection and {busy_loops} busy loop(s), {controller.upper()}, "
             f"{duration_s:g} s: {s.timeout_samples} samples at 0 V (command timeouts), "
             f"{s.missing} missing, {s.late} late" + (
                 "" if j is None else f"; loop jitter p99 {j.p99_ms:.3f} ms, max "
                 f"{j.max_ms:.3f} ms, {j.overruns} overruns ({j.slipped_s:.3f} s slipped)"),
             *said[:1],
             "load CPU over the run (s): " + ", ".join(
                 f"{name} {cpu:.1f}" for name, cpu in run.load_cpu_s.items())]
    rates = sorted(run.hz_rates_hz)
    lines.append(f"`topic hz` saw the run: {len(rates)} readings, median "
                 f"{rates[len(rates) // 2]:.1f} Hz" if rates else
                 "`topic hz` printed no rate: the tools did not see the run (no load on it)")
    if run.tools_exited:
        lines.append(f"inspection tools that ended early: {run.tools_exited}")
    return "\n".join(lines + [cpu_table({f"realtime {controller}": run.outcome.node_cpu_us})]), \
        s.timeout_samples > 0
