"""The in-process Monte Carlo runs as an engine (evaluation.study.Engine): no graph.

Each chunk of runs of one controller is one vectorised batch (heli_core.simulate) in a worker
process of a concurrent.futures executor: local processes by default, or any other executor
(a Dask client's, tools.cluster). Rows as evaluation.montecarlo writes them.
"""

from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from heli_core.scenario import load_scenario, with_overrides
from heli_core.simulate import simulate_batch
from heli_sil.evaluation.study import MonteCarloSettings, Study


def chunk_worker(scenario_file: str, overrides: tuple[tuple[str, Any], ...], controller: str,
                 runs: list[int], seeds: list[int], duration_s: float | None
                 ) -> list[dict[str, Any]]:
    """In a worker process: one vectorised batch of runs."""
    loaded = load_scenario(scenario_file, check=not overrides)  # with them: checked by them
    if overrides:
        loaded = with_overrides(loaded, dict(overrides))
    mae = simulate_batch(loaded, controller, seeds, duration_s=duration_s)
    return [{"controller": controller, "run": i, "seed": s, "mae_theta_deg": repr(float(m[0])),
             "mae_psi_deg": repr(float(m[1])), "failure": ""}
            for i, s, m in zip(runs, seeds, mae, strict=True)]


class InProcessPool:
    """The in-process runs (heli_core.simulate, vectorised) on an executor: no graph.

    Local processes by default; any concurrent.futures executor (a Dask client's, in
    tools.cluster) runs the same chunks.
    """

    def __init__(self, jobs: int = 1, chunk: int = 250, executor: Executor | None = None
                 ) -> None:
        self.jobs, self.chunk, self.executor = jobs, chunk, executor

    def run(self, settings: MonteCarloSettings, todo: list[tuple[str, int, int]],
            out_dir: Path, study: Study) -> None:
        """Every run of ``todo`` in chunks of ``chunk`` (per controller)."""
        if self.executor is not None:
            self._chunks(settings, todo, study, self.executor)
            return
        with ProcessPoolExecutor(max_workers=max(1, self.jobs)) as pool:
            self._chunks(settings, todo, study, pool)

    def _chunks(self, settings: MonteCarloSettings, todo: list[tuple[str, int, int]],
                study: Study, executor: Executor) -> None:
        mine = {c: [(run, seed) for cc, run, seed in todo if cc == c]
                for c in settings.controllers}
        tasks = [(c, runs[i:i + self.chunk]) for c, runs in mine.items()
                 for i in range(0, len(runs), self.chunk)]
        futures = [executor.submit(chunk_worker, settings.scenario_file, settings.overrides,
                                   c, [r for r, _ in part], [s for _, s in part],
                                   settings.duration_s)
                   for c, part in tasks if part]
        try:
            for f in _as_completed(futures):
                study.record(f.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _as_completed(futures: list[Future[Any]]) -> Any:
    """Like concurrent.futures.as_completed, but wakes every 0.2 s so Ctrl-C gets through."""
    remaining = set(futures)
    while remaining:
        finished, remaining = wait(remaining, timeout=0.2, return_when=FIRST_COMPLETED)
        yield from finished
