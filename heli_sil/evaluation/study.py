"""A study's bookkeeping, and the interface of the engines that run it (no engine here).

The Monte Carlo (evaluation.montecarlo) knows what to run and keeps the rows; an ``Engine``
runs the runs and hands each row to ``Study.record`` and each fault to ``Study.fault``. The
engines that start graphs (graphs that stay up, Dask) live in the tools layer
(tools.engines, tools.cluster) and are passed in: nothing here starts a process.

A fault is a process of a graph that died during a run (a node, the fork server, the worker
that holds the graph): the engine takes the graph down, redoes the run once on a fresh one
with the same seed (lockstep is deterministic: the same row), and reports one ``Fault`` with
the outcome. A run whose retry failed too is a row with its ``failure`` reason; once more runs
of this invocation than ``max_failures`` have failed so, ``TooManyFailures`` stops the study.
A run that ended badly by itself (a user's controller that crashed, a plant fault) is a result,
a failed row as before, and does not count against the limit: only our graph's faults do.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from heli_core.errors import HeliSilError

MAX_FAILURES_FRACTION = 0.02  # the default --max-failures: this share of the runs (at least 2)
RETRIED = "retried on a fresh graph"


class TooManyFailures(HeliSilError):
    """More runs failed than the study allows (--max-failures): it stops, rows kept."""


def default_max_failures(total_runs: int) -> int:
    """A small fraction of the runs: a graph that dies on every run stops the study soon."""
    return max(2, math.ceil(MAX_FAILURES_FRACTION * total_runs))


@dataclass(frozen=True)
class Fault:
    """A process of a run's graph that died, and what became of the run."""

    controller: str
    run: int  # the study's run number
    seed: int
    node: str  # "heli_plant", "fork server", "graph worker"
    how: str  # "killed by SIGKILL", "exit 1", or what went wrong
    outcome: str  # "retried on a fresh graph: done", "... : failed again (...)"

    def line(self, with_controller: bool = True) -> str:
        """The terminal's one line for it (the controller named if the study has several)."""
        who = f"{self.controller} run {self.run}" if with_controller else f"run {self.run}"
        return f"{who} (seed {self.seed}): {self.node} {self.how}; {self.outcome}"


RECORDED_FAILED = "recorded as failed"


def retried(done: bool, why: str = "") -> str:
    """A Fault's outcome: the retry's result."""
    return f"{RETRIED}: done" if done else f"{RETRIED}: failed again ({why}); {RECORDED_FAILED}"


class Study:
    """Where an engine's rows and faults go: the run table, the terminal, the limit."""

    def __init__(self, record_rows: Callable[[list[dict[str, Any]]], None],
                 say: Callable[[str], None], max_failures: int, log_path: Any = None,
                 controllers: int = 1) -> None:
        self._record_rows, self._say = record_rows, say
        self._named = controllers > 1
        self.max_failures = max_failures
        self.log_path = log_path  # the engines' own log records go here, not to the terminal
        self.faults: list[Fault] = []
        self.failed_rows: list[dict[str, Any]] = []  # this invocation's, for any reason
        self.failures: list[dict[str, Any]] = []  # ... those the graph's faults made
        self._doomed: set[tuple[str, int]] = set()  # a fault said: its row is a failure

    def record(self, rows: list[dict[str, Any]]) -> None:
        """Keep finished rows; TooManyFailures once more than ``max_failures`` have failed."""
        self._record_rows(rows)
        self.failed_rows.extend(r for r in rows if r.get("failure"))
        self.failures.extend(r for r in rows if r.get("failure")
                             and (r["controller"], int(r["run"])) in self._doomed)
        if len(self.failures) > self.max_failures:
            last = self.failures[-1]
            raise TooManyFailures(
                f"the study stopped: {len(self.failures)} runs failed, more than "
                f"--max-failures {self.max_failures} (last: {last['controller']} run "
                f"{last['run']} (seed {last['seed']}): {last['failure']}); the rows so far are "
                "kept, a re-run resumes")

    def fault(self, fault: Fault) -> None:
        """A process died in a run: one line on the terminal."""
        self.faults.append(fault)
        if fault.outcome.endswith(RECORDED_FAILED):
            self._doomed.add((fault.controller, fault.run))
        self._say(fault.line(self._named))

    def summary(self) -> str:
        """Retries and failures, with their reasons (one line each)."""
        lines = [f"retries: {len(self.faults)}; runs failed after their retry: "
                 f"{len(self.failures)} (--max-failures {self.max_failures}); failed rows: "
                 f"{len(self.failed_rows)}"]
        lines += [f"  retry: {f.line(self._named)}" for f in self.faults]
        lines += [f"  failed: {r['controller']} run {r['run']} (seed {r['seed']}): "
                  f"{r['failure']}" for r in self.failed_rows]
        return "\n".join(lines)


@dataclass(frozen=True)
class MonteCarloSettings:
    """What defines a Monte Carlo (a resumed one must have the same)."""

    runs: int
    controllers: tuple[str, ...]
    seed: int
    through_graph: bool
    scenario_file: str
    scenario_sha256: str
    duration_s: float | None = None
    overrides: tuple[tuple[str, Any], ...] = ()
    # (label, argv) of each user's controller; its label is among ``controllers``
    external: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def command_of(self, controller: str) -> list[str] | None:
        """The argv of an external controller, None for ours."""
        return next((list(argv) for label, argv in self.external if label == controller), None)


class Engine(Protocol):
    """Runs a study's runs: each (controller, run, seed) of ``todo``, its row to ``study``."""

    def run(self, settings: MonteCarloSettings, todo: list[tuple[str, int, int]],
            out_dir: Path, study: Study) -> None:
        """Run ``todo``; return when every run has a row (or raise, rows kept)."""
