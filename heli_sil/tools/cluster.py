"""The through-graph Monte Carlo on Dask distributed: each run a task, each worker one graph.

A worker keeps one graph that stays up (tools.session.PersistentGraph) for all the runs it is
given, on a ROS domain of its own (the domain lease is per machine, so workers on one machine
never share one). The graph lives in a thread of its own (``GraphKeeper``): its nodes die with
that thread (orchestrator: parent-death signal), and a task thread that Dask retires must not
take the graph with it. A task runs one run and ships back its row and its bag (a tar of the
bag directory); the client writes both (evaluation.montecarlo records the row, resumable).

A worker that dies (killed, its machine gone) takes its graph's processes with it; Dask gives
its unfinished task to another worker, which runs it again from the reset: one row per run,
never two (a task is a run key; the client keeps the first result of each).

Start a cluster by hand (docs: README, "Monte Carlo on a cluster"):
``dask scheduler`` on one machine, ``dask worker tcp://HOST:8786 --nthreads 1`` on each, then
``heli-sil montecarlo --through-graph --cluster tcp://HOST:8786``.
"""

from __future__ import annotations

import io
import os
import queue
import shutil
import tarfile
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from distributed import Client, LocalCluster, WorkerPlugin, as_completed, get_worker

from heli_core.config import ConfigError

PLUGIN_NAME = "heli-sil-graph-keeper"


class GraphKeeper(WorkerPlugin):
    """A worker's graph, in a thread that owns it; runs are handed to it one at a time."""

    name = PLUGIN_NAME

    def setup(self, worker: Any) -> None:  # noqa: D102
        self._jobs: queue.Queue[Any] = queue.Queue()
        self._graph: Any = None
        self._scenario: str | None = None
        self._tmp = tempfile.TemporaryDirectory(prefix="heli-sil-worker-")
        self._thread = threading.Thread(target=self._serve, name="heli-sil-graph", daemon=True)
        self._thread.start()
        worker.heli_sil_graph_keeper = self

    def teardown(self, worker: Any) -> None:  # noqa: D102
        self._jobs.put(None)
        self._thread.join(timeout=120)
        self._tmp.cleanup()

    def run(self, job: Callable[[Any, Path], Any], scenario_file: str) -> Any:
        """Run ``job(graph, scratch_dir)`` in the graph's thread; its result (or its error)."""
        done: queue.Queue[tuple[bool, Any]] = queue.Queue()
        self._jobs.put((job, scenario_file, done))
        ok, value = done.get()
        if not ok:
            raise value
        return value

    def _serve(self) -> None:
        from heli_sil.tools.session import PersistentGraph
        log = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 (the graph's output)
        try:
            while (item := self._jobs.get()) is not None:
                job, scenario_file, done = item
                try:
                    if self._graph is not None and self._scenario != scenario_file:
                        self._graph.close()  # another study: its own graph
                        self._graph = None
                    if self._graph is None:
                        self._graph = PersistentGraph(Path(scenario_file), out=log)
                        self._scenario = scenario_file
                    done.put((True, job(self._graph, Path(self._tmp.name))))
                except BaseException as err:  # the graph cannot go on: a fresh one next time
                    if self._graph is not None:
                        self._graph.close()
                        self._graph = None
                    done.put((False, err))
        finally:
            if self._graph is not None:
                self._graph.close()
            log.close()


def _run_task(settings: Any, controller: str, run: int, seed: int) -> dict[str, Any]:
    """On a worker: one run in its graph; the row and the bag (tar bytes)."""
    keeper: GraphKeeper | None = getattr(get_worker(), "heli_sil_graph_keeper", None)
    if keeper is None:
        raise RuntimeError("this Dask worker has no heli-sil graph keeper (plugin not set up)")

    def job(graph: Any, scratch: Path) -> dict[str, Any]:
        from heli_sil.evaluation.montecarlo import run_in_graph
        bag = scratch / f"{controller}_{run:04d}"
        if bag.exists():
            shutil.rmtree(bag)
        row = run_in_graph(graph, settings, controller, run, seed, bag)
        if row is None:
            raise RuntimeError("the run was stopped")
        data = io.BytesIO()
        with tarfile.open(fileobj=data, mode="w") as tar:
            tar.add(bag, arcname=bag.name)
        shutil.rmtree(bag)
        return {"row": row, "bag": data.getvalue()}

    return keeper.run(job, settings.scenario_file)  # type: ignore[no-any-return]


def connect(address: str | None, jobs: int) -> tuple[Client, LocalCluster | None]:
    """A client of the cluster at ``address``, or of a local cluster of ``jobs`` workers.

    Each worker runs one task at a time (one graph, one run); a joined cluster's workers
    should be started with ``--nthreads 1`` for the same reason.
    """
    cluster = None
    if address is None:
        cluster = LocalCluster(n_workers=max(1, jobs), threads_per_worker=1, processes=True,
                               dashboard_address=None)
    try:
        client = Client(cluster if cluster is not None else address, timeout=30)
    except OSError as err:
        if cluster is not None:
            cluster.close()
        raise ConfigError(f"cannot reach the Dask scheduler at {address}: {err}") from None
    client.register_plugin(GraphKeeper(), name=PLUGIN_NAME)
    return client, cluster


def run_on_cluster(client: Client, settings: Any, todo: list[tuple[str, int, int]],
                   out_dir: Path, record: Callable[[list[dict[str, Any]]], None]) -> None:
    """Every run of ``todo`` as a task; rows recorded and bags written as they come back."""
    bags = out_dir / "bags"
    bags.mkdir(parents=True, exist_ok=True)
    futures = {client.submit(_run_task, settings, c, run, seed, pure=False,
                             key=f"heli-sil-run-{c}-{run}-{os.getpid()}-{id(todo)}"): (c, run)
               for c, run, seed in todo}
    try:  # one future per run, each completes once: one row per run, even after a retry
        for future in as_completed(futures):
            key = futures[future]
            result = future.result()  # a run that raised: the Monte Carlo stops (its error)
            target = bags / f"{key[0]}_{key[1]:04d}"
            if target.exists():
                shutil.rmtree(target)
            with tarfile.open(fileobj=io.BytesIO(result["bag"]), mode="r") as tar:
                tar.extractall(bags, filter="data")
            record([result["row"]])
    finally:
        for future in futures:
            future.cancel()
