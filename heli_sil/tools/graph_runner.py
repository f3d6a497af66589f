"""A study's runs on a graph that stays up, each retried once on a fresh graph.

``GraphRunner`` keeps one PersistentGraph (tools.persistent_graph). If a process of it dies in a
run (NodeDied: a node, or the fork server), or the run cannot be finished (an order not
answered, a bag short), it takes the graph down, starts a fresh one and redoes the run once
with the same seed (lockstep is deterministic: the same row); a second failure makes the run a
failed row with both reasons. Either way one Fault says what happened. Used by the local graph
pool (tools.engines), the Dask workers (tools.cluster) and ``bench study``.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from heli_core.errors import HeliSilError
from heli_core.scenario import LoadedScenario
from heli_sil.evaluation.montecarlo import failed_row, run_in_graph, scenario_of
from heli_sil.evaluation.study import Fault, MonteCarloSettings, retried
from heli_sil.tools.forkserver import ForkServerError
from heli_sil.tools.persistent_graph import NodeDied, PersistentGraph

# what a graph's failure during a run can raise: a process died, an order was not answered, a
# bag came out short, the graph could not start (no domain, no fork server, DDS)
GRAPH_FAULTS = (HeliSilError, ForkServerError, OSError)


def describe_fault(err: BaseException) -> tuple[str, str]:
    """(the process, how) of a graph's failure: ('heli_plant', 'killed by SIGKILL')."""
    if isinstance(err, NodeDied):
        return err.node, err.how
    first = str(err).splitlines()[0] if str(err) else type(err).__name__
    return "the graph", f"failed: {first}"


class GraphRunner:
    """A graph that stays up and the runs done in it, each retried once on a fresh graph."""

    def __init__(self, scenario_file: str, log: IO[str],
                 on_fault: Callable[[Fault], None]) -> None:
        self.scenario_file, self.log, self.on_fault = scenario_file, log, on_fault
        self.graph: PersistentGraph | None = None
        self.graphs_started = 0
        self.on_graph: Callable[[str, PersistentGraph], None] | None = None  # bench: RSS
        self._loaded: tuple[Any, LoadedScenario] | None = None  # (file, overrides), scenario

    def run(self, settings: MonteCarloSettings, controller: str, run: int, seed: int, bag: Path,
            stop: Any = None, loaded: Any = None, retry: bool = True) -> dict[str, Any] | None:
        """Its row (None: ``stop`` stopped it); a failed row if it failed twice."""
        loaded = loaded or self._scenario(settings)
        first: tuple[str, str] | None = None
        for _ in range(2 if retry else 1):
            if bag.exists():
                shutil.rmtree(bag)  # an unfinished bag, from an interrupted or failed try
            try:
                if self.graph is None:
                    self.graph = PersistentGraph(Path(self.scenario_file), out=self.log)
                    self.graphs_started += 1
                    if self.on_graph is not None:
                        self.on_graph("start", self.graph)
                row = run_in_graph(self.graph, settings, controller, run, seed, bag, stop,
                                   loaded)
            except GRAPH_FAULTS as err:
                self.close()
                node, how = describe_fault(err)
                if first is not None:
                    self.on_fault(Fault(controller, run, seed, *first,
                                        retried(False, f"{node} {how}")))
                    return failed_row(controller, run, seed, f"{first[0]} {first[1]}; "
                                      f"{node} {how} on a fresh graph")
                first = (node, how)
                continue
            if first is not None:
                self.on_fault(Fault(controller, run, seed, *first, retried(True)))
            return row
        assert first is not None  # no retry asked: the one try failed
        return failed_row(controller, run, seed, f"{first[0]} {first[1]}")

    def _scenario(self, settings: MonteCarloSettings) -> LoadedScenario:
        """The runs' scenario (its file, its overrides), loaded once for all of them."""
        key = (str(settings.scenario_file), tuple(settings.overrides))
        if self._loaded is None or self._loaded[0] != key:
            self._loaded = key, scenario_of(settings.scenario_file, dict(settings.overrides))
        return self._loaded[1]

    def close(self) -> None:
        """Take the graph down (a fresh one is started for the next run)."""
        if self.graph is not None:
            if self.on_graph is not None:
                self.on_graph("end", self.graph)
            try:
                self.graph.close()
            finally:
                self.graph = None
