"""The engines that run a Monte Carlo (evaluation.study.Engine), chosen by ``EngineKind``.

- ``POOL``: the in-process runs in this machine's processes (tools.inprocess);
- ``GRAPHS``: graphs that stay up (tools.persistent_graph), one per worker process of this machine;
- ``DASK``: either of those as tasks of a Dask cluster (tools.cluster).

A run through a graph that stays up is done by a tools.graph_runner.GraphRunner, which redoes
a run once on a fresh graph when a process of the graph dies. A worker process of
``GraphPool`` that dies is replaced; its run in progress is redone by the new one, once, as a
node's death is.
"""

from __future__ import annotations

import multiprocessing
import queue
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

from heli_core.config import ConfigError
from heli_sil.evaluation.montecarlo import failed_row
from heli_sil.evaluation.study import Engine, Fault, MonteCarloSettings, Study, retried
from heli_sil.tools.graph_runner import GraphRunner
from heli_sil.tools.inprocess import InProcessPool


class EngineKind(Enum):
    """Which engine runs a Monte Carlo."""

    POOL = "pool"
    GRAPHS = "graphs"
    DASK = "dask"

    @classmethod
    def choose(cls, engine: str | None, through_graph: bool, cluster: str | None
               ) -> EngineKind:
        """The CLI's choice: ``--engine pool|dask`` (default: dask through the graph)."""
        if engine not in (None, "pool", "dask"):
            raise ConfigError(f"unknown engine {engine!r}; choose pool or dask")
        if cluster is not None and engine == "pool":
            raise ConfigError("--cluster runs on Dask: leave out --engine pool")
        if engine == "dask" or (engine is None and (through_graph or cluster is not None)):
            return cls.DASK
        return cls.GRAPHS if through_graph else cls.POOL


def make_engine(kind: EngineKind, jobs: int, chunk: int = 250, cluster: str | None = None
                ) -> Engine:
    """The engine of ``kind`` with ``jobs`` workers (DASK: at ``cluster``, else local)."""
    if kind is EngineKind.POOL:
        return InProcessPool(jobs, chunk)
    if kind is EngineKind.GRAPHS:
        return GraphPool(jobs)
    from heli_sil.tools.cluster import DaskEngine  # defers Dask (distributed: 1 s to import)
    return DaskEngine(jobs, chunk, cluster)


@dataclass(frozen=True)
class _Row:
    """A worker's result: one run's row."""

    row: dict[str, Any]


@dataclass(frozen=True)
class _Faulted:
    """A worker's fault report (a node died; the run was retried or failed)."""

    fault: Fault


@dataclass(frozen=True)
class _Up:
    """Worker ``index``'s first graph is up."""

    index: int


@dataclass(frozen=True)
class _Exited:
    """Worker ``index`` is done (its share, or stopped)."""

    index: int


_Message = _Row | _Faulted | _Up | _Exited  # what a worker puts on the results queue


def _graph_worker(index: int, settings: MonteCarloSettings, tasks: list[tuple[str, int, int]],
                  out_dir: Path, results: Any, stop: Any, retry_first: bool) -> None:
    """In a worker process: a GraphRunner for ``tasks``; a _Message per result.

    ``retry_first``: False when the first task is already the retry of a run whose worker
    died (it gets no second one). The parent stops it through ``stop`` (Ctrl-C reaches only
    the parent): the running run is stopped where it is and not counted.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    bags = out_dir / "bags"
    bags.mkdir(parents=True, exist_ok=True)
    with (bags / f"graph_{index}.log").open("a", encoding="utf-8") as log:
        runner = GraphRunner(settings.scenario_file, log, lambda f: results.put(_Faulted(f)))
        runner.on_graph = lambda event, _graph: results.put(_Up(index)) if (
            event == "start") else None
        try:
            for k, (controller, run, seed) in enumerate(tasks):
                if stop.is_set():
                    break
                row = runner.run(settings, controller, run, seed,
                                 bags / f"{controller}_{run:04d}", stop,
                                 retry=retry_first or k > 0)
                if row is None:
                    break  # stopped by us (Ctrl-C): not a result, redone on resume
                results.put(_Row(row))
        finally:
            runner.close()
            results.put(_Exited(index))


class GraphPool:
    """``jobs`` graphs that stay up, in worker processes of this machine (spawned)."""

    def __init__(self, jobs: int = 1) -> None:
        self.jobs = max(1, jobs)
        self.stats: dict[str, float] = {}  # graphs_up_s, runs_s (wall s)

    def run(self, settings: MonteCarloSettings, todo: list[tuple[str, int, int]],
            out_dir: Path, study: Study) -> None:
        """Each worker an interleaved share of ``todo``; a dead worker's share goes on."""
        ctx = multiprocessing.get_context("spawn")  # rclpy in a fresh interpreter per graph
        results, stop = ctx.Queue(), ctx.Event()
        shares = {j: share for j in range(self.jobs) if (share := todo[j::self.jobs])}
        redone: set[tuple[str, int]] = set()  # runs whose worker died once already
        workers: dict[int, Any] = {}

        def start(j: int, retry_first: bool = True) -> None:
            workers[j] = ctx.Process(target=_graph_worker, name=f"heli-sil-graph-{j}", args=(
                j, settings, shares[j], out_dir, results, stop, retry_first))
            workers[j].start()

        started = time.monotonic()
        for j in shares:
            start(j)
        exited: set[int] = set()
        up: dict[int, float] = {}  # when each worker's first graph was up
        try:
            while len(exited) < len(workers):
                try:
                    message: _Message = results.get(timeout=0.2)
                except queue.Empty:
                    self._replace_dead(workers, exited, shares, redone, study, start)
                    continue
                match message:
                    case _Row(row):
                        for share in shares.values():
                            if share and share[0][:2] == (row["controller"], row["run"]):
                                share.pop(0)  # each worker does its share in order
                                break
                        study.record([row])
                    case _Faulted(fault):
                        study.fault(fault)
                    case _Up(index):
                        up.setdefault(index, time.monotonic())
                    case _Exited(index):
                        exited.add(index)
        finally:
            stop.set()
            for w in workers.values():
                w.join(timeout=60)
                if w.is_alive():
                    w.terminate()
        if len(up) == len(shares):  # bench montecarlo: start-up, and the runs once all were up
            self.stats["graphs_up_s"] = max(up.values()) - started
            self.stats["runs_s"] = time.monotonic() - max(up.values())

    @staticmethod
    def _replace_dead(workers: dict[int, Any], exited: set[int],
                      shares: dict[int, list[tuple[str, int, int]]],
                      redone: set[tuple[str, int]], study: Study,
                      start: Callable[[int, bool], None]) -> None:
        """A worker that died without its exit word: its run in progress is redone, once."""
        for j, w in list(workers.items()):
            if j in exited or w.exitcode is None:
                continue
            code = w.exitcode
            how = (f"killed by {signal.Signals(-code).name}" if code < 0 else f"exit {code}")
            if not shares[j]:
                exited.add(j)
                continue
            controller, run, seed = shares[j][0]
            if (controller, run) in redone:  # its retry's worker died too
                shares[j].pop(0)
                study.fault(Fault(controller, run, seed, "graph worker", how,
                                  retried(False, f"graph worker {how}")))
                study.record([failed_row(controller, run, seed, f"graph worker {how}, twice")])
                if not shares[j]:
                    exited.add(j)
                    continue
                start(j, True)
                continue
            redone.add((controller, run))
            study.fault(Fault(controller, run, seed, "graph worker", how,
                              "retried on a fresh graph (a new worker)"))
            start(j, False)
