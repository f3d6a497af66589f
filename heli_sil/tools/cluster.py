"""The through-graph Monte Carlo on Dask distributed: each run a task, each worker one graph.

A worker keeps one graph that stays up (tools.persistent_graph) for all the runs it is
given, on a ROS domain of its own (the domain lease is per machine, so workers on one machine
never share one). The graph lives in a thread of its own (``GraphKeeper``): its nodes die with
that thread (orchestrator: parent-death signal), and a task thread that Dask retires must not
take the graph with it. A task runs one run and ships back its row and its bag (a tar of the
bag directory); the client writes both (evaluation.montecarlo records the row, resumable).

A worker that dies (killed, its machine gone) takes its graph's processes with it; Dask gives
its unfinished task to another worker, which runs it again from the reset: one row per run,
never two (a task is a run key; the client keeps the first result of each). A second death
with the same task makes the run a failed row. A node of a worker's graph that dies costs the
run one retry on a fresh graph, in the worker (tools.engines.GraphRunner).

Dask's log records, the client's and the workers', go to the study's ``engine.log``
(``logs_to``): the terminal keeps the study's own lines.

Start a cluster by hand (docs: README, "Monte Carlo on a cluster"):
``dask scheduler`` on one machine, ``dask worker tcp://HOST:8786 --nthreads 1`` on each, then
``heli-sil montecarlo --through-graph --cluster tcp://HOST:8786``.
"""

from __future__ import annotations

import io
import logging
import os
import queue
import shutil
import tarfile
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import IO, Any, cast

import dask
from distributed import Client, LocalCluster, WorkerPlugin, as_completed, get_worker

from heli_core.config import ConfigError
from heli_sil.evaluation.montecarlo import failed_row
from heli_sil.evaluation.study import Fault, MonteCarloSettings, Study
from heli_sil.tools.graph_runner import GraphRunner
from heli_sil.tools.inprocess import InProcessPool
from heli_sil.tools.supervise import Discard

PLUGIN_NAME = "heli-sil-graph-keeper"
ENGINE_LOGGERS = ("distributed", "tornado", "asyncio")  # whose records go to the log file


@contextmanager
def logs_to(path: Path | None) -> Iterator[None]:
    """While in it, the engine's log records (ENGINE_LOGGERS) go to ``path``, not the terminal.

    The terminal keeps the study's own lines: the progress bar and one line per fault.
    """
    if path is None:
        yield
        return
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    saved = []
    for name in ENGINE_LOGGERS:
        logger = logging.getLogger(name)
        saved.append((logger, list(logger.handlers), logger.propagate))
        logger.handlers = [handler]
        logger.propagate = False
    try:
        yield
    finally:
        for logger, handlers, propagate in saved:
            logger.handlers, logger.propagate = handlers, propagate
        handler.close()


class GraphKeeper(WorkerPlugin):
    """A worker's graph, in a thread that owns it; runs are handed to it one at a time."""

    name = PLUGIN_NAME

    def __init__(self, log_path: str | None = None) -> None:
        self.log_path = log_path  # the study's engine log: this worker's records go there too

    def setup(self, worker: Any) -> None:  # noqa: D102
        if self.log_path is not None:
            self._logs = logs_to(Path(self.log_path))
            self._logs.__enter__()
        self._jobs: queue.Queue[Any] = queue.Queue()
        self._runner: GraphRunner | None = None
        self._scenario: str | None = None
        self._tmp = tempfile.TemporaryDirectory(prefix="heli-sil-worker-")
        self._thread = threading.Thread(target=self._serve, name="heli-sil-graph", daemon=True)
        self._thread.start()
        worker.heli_sil_graph_keeper = self

    def teardown(self, worker: Any) -> None:  # noqa: D102
        self._jobs.put(None)
        self._thread.join(timeout=120)
        self._tmp.cleanup()

    def run(self, job: Callable[[GraphRunner, Path], Any], scenario_file: str) -> Any:
        """Run ``job(runner, scratch_dir)`` in the graph's thread; its result (or its error)."""
        done: queue.Queue[tuple[bool, Any]] = queue.Queue()
        self._jobs.put((job, scenario_file, done))
        ok, value = done.get()
        if not ok:
            raise value
        return value

    def _serve(self) -> None:
        # the graph's output, printed to and dropped (not /dev/null's buffered writer: supervise)
        log = cast(IO[str], Discard())
        try:
            while (item := self._jobs.get()) is not None:
                job, scenario_file, done = item
                try:
                    if self._runner is not None and self._scenario != scenario_file:
                        self._runner.close()  # another study: its own graph
                        self._runner = None
                    if self._runner is None:
                        self._runner = GraphRunner(scenario_file, log, lambda f: None)
                        self._scenario = scenario_file
                    done.put((True, job(self._runner, Path(self._tmp.name))))
                except BaseException as err:  # the graph cannot go on: a fresh one next time
                    if self._runner is not None:
                        self._runner.close()
                    done.put((False, err))
        finally:
            if self._runner is not None:
                self._runner.close()
            log.close()


def _run_task(settings: MonteCarloSettings, controller: str, run: int, seed: int
              ) -> dict[str, Any]:
    """On a worker: one run in its graph (retried once on a fresh one); row, bag, faults."""
    keeper: GraphKeeper | None = getattr(get_worker(), "heli_sil_graph_keeper", None)
    if keeper is None:
        raise RuntimeError("this Dask worker has no heli-sil graph keeper (plugin not set up)")

    def job(runner: GraphRunner, scratch: Path) -> dict[str, Any]:
        faults: list[Fault] = []
        runner.on_fault = faults.append
        bag = scratch / f"{controller}_{run:04d}"
        row = runner.run(settings, controller, run, seed, bag)
        if row is None:
            raise RuntimeError(f"run {run} was stopped")
        data = io.BytesIO()
        if bag.exists():
            with tarfile.open(fileobj=data, mode="w") as tar:
                tar.add(bag, arcname=bag.name)
            shutil.rmtree(bag)
        return {"row": row, "bag": data.getvalue(), "faults": [asdict(f) for f in faults]}

    return keeper.run(job, settings.scenario_file)  # type: ignore[no-any-return]


def connect(address: str | None, jobs: int, log_path: Path | None = None
            ) -> tuple[Client, LocalCluster | None]:
    """A client of the cluster at ``address``, or of a local cluster of ``jobs`` workers.

    Each worker runs one task at a time (one graph, one run); a joined cluster's workers
    should be started with ``--nthreads 1`` for the same reason. A worker that dies with a
    task has it given to another once (allowed-failures 1): a second death fails the run.
    """
    cluster = None
    if address is None:
        with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
            cluster = LocalCluster(n_workers=max(1, jobs), threads_per_worker=1,
                                   processes=True, dashboard_address=None)
    try:
        client = Client(cluster if cluster is not None else address, timeout=30)
    except OSError as err:
        if cluster is not None:
            cluster.close()
        raise ConfigError(f"cannot reach the Dask scheduler at {address}: {err}") from None
    # a local cluster's workers log to the study's file; a joined one's log where they run
    keeper_log = str(log_path) if log_path is not None and address is None else None
    client.register_plugin(GraphKeeper(keeper_log), name=PLUGIN_NAME)
    return client, cluster


class DaskEngine:
    """A study's runs as Dask tasks: through the graph (one run a task), or in-process chunks."""

    def __init__(self, jobs: int = 1, chunk: int = 250, address: str | None = None) -> None:
        self.jobs, self.chunk, self.address = jobs, chunk, address

    def run(self, settings: MonteCarloSettings, todo: list[tuple[str, int, int]], out_dir: Path,
            study: Study) -> None:
        """Connect (or start a local cluster), run ``todo``, close; engine logs to the file."""
        with logs_to(study.log_path):
            client, local = connect(self.address, self.jobs, study.log_path)
            try:
                if settings.through_graph:
                    run_on_cluster(client, settings, todo, out_dir, study)
                else:  # the cluster as a concurrent.futures executor: the pool's own loop
                    InProcessPool(self.jobs, self.chunk, client.get_executor(pure=False)).run(
                        settings, todo, out_dir, study)
            finally:
                client.close()
                if local is not None:
                    local.close()


def run_on_cluster(client: Client, settings: MonteCarloSettings, todo: list[tuple[str, int, int]],
                   out_dir: Path, study: Study) -> None:
    """Every run of ``todo`` as a task; rows recorded and bags written as they come back."""
    bags = out_dir / "bags"
    bags.mkdir(parents=True, exist_ok=True)
    futures = {client.submit(_run_task, settings, c, run, seed, pure=False,
                             key=f"heli-sil-run-{c}-{run}-{os.getpid()}-{id(todo)}"):
               (c, run, seed) for c, run, seed in todo}
    try:  # one future per run, each completes once: one row per run, even after a retry
        for future in as_completed(futures):
            c, run, seed = futures[future]
            try:
                result = future.result()
            except Exception as err:  # its worker died twice (KilledWorker), or the task
                how = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
                study.fault(Fault(c, run, seed, "Dask worker", how, "recorded as failed"))
                study.record([failed_row(c, run, seed, f"Dask task failed: {how}")])
                continue
            for fault in result["faults"]:
                study.fault(Fault(**fault))
            target = bags / f"{c}_{run:04d}"
            if target.exists():
                shutil.rmtree(target)
            if result["bag"]:
                with tarfile.open(fileobj=io.BytesIO(result["bag"]), mode="r") as tar:
                    tar.extractall(bags, filter="data")
            study.record([result["row"]])
    finally:
        for future in futures:
            future.cancel()
