"""The paper's Monte Carlo: N runs per controller, in-process (vectorised) or through the graph.

Run i of a controller uses seed ``run_seeds(S, N)[i]`` (heli_core.seeding), the same
in-process and through the graph, so both give the same per-run MAE. Results go to
``<out>/runs.csv`` one row per finished run (appended as runs finish); re-running with the
same settings resumes: finished runs are kept, the rest is done (an unfinished bag is removed
and redone). ``<out>/montecarlo.json`` holds the settings and the table.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import sys
import threading
from concurrent.futures import (
    FIRST_COMPLETED,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    wait,
)
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from heli_core.config import ConfigError
from heli_core.law import law_names
from heli_core.scenario import LoadedScenario, load_scenario
from heli_core.seeding import run_seeds
from heli_core.simulate import simulate_batch

CSV_FIELDS = ["controller", "run", "seed", "mae_theta_deg", "mae_psi_deg"]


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


@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation (ddof = 1) of one column."""

    mean: float
    std: float
    n: int


def table(rows: list[dict[str, Any]], controllers: tuple[str, ...]
          ) -> dict[str, dict[str, Stat]]:
    """{controller: {"theta": Stat, "psi": Stat}} over the rows."""
    out: dict[str, dict[str, Stat]] = {}
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        cols = {}
        for angle in ("theta", "psi"):
            values = np.array([float(r[f"mae_{angle}_deg"]) for r in mine])
            std = float(values.std(ddof=1)) if len(values) > 1 else float("nan")
            cols[angle] = Stat(float(values.mean()) if len(values) else float("nan"), std,
                               len(values))
        out[c] = cols
    return out


def format_table(t: dict[str, dict[str, Stat]]) -> str:
    """Table 1 as text: mean +- std (deg) per controller and angle."""
    lines = [f"{'controller':<10} {'N':>5} {'MAE theta (deg)':>22} {'MAE psi (deg)':>22}"]
    for c, cols in t.items():
        th, ps = cols["theta"], cols["psi"]
        lines.append(f"{c:<10} {th.n:>5} {th.mean:>12.4f} ± {th.std:<7.4f} "
                     f"{ps.mean:>12.4f} ± {ps.std:<7.4f}")
    return "\n".join(lines)


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _read_rows(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _chunk_worker(scenario_file: str, overrides: tuple[tuple[str, Any], ...], controller: str,
                  runs: list[int], seeds: list[int], duration_s: float | None
                  ) -> list[dict[str, Any]]:
    """In a worker process: one vectorised batch of runs."""
    from heli_core.scenario import with_overrides
    loaded = load_scenario(scenario_file)
    if overrides:
        loaded = with_overrides(loaded, dict(overrides))
    mae = simulate_batch(loaded, controller, seeds, duration_s=duration_s)
    return [{"controller": controller, "run": i, "seed": s, "mae_theta_deg": repr(float(m[0])),
             "mae_psi_deg": repr(float(m[1]))} for i, s, m in zip(runs, seeds, mae, strict=True)]


def _graph_worker(loaded: LoadedScenario, settings: MonteCarloSettings, controller: str,
                  run: int, seed: int, out_dir: Path, stop: threading.Event
                  ) -> dict[str, Any] | None:
    """In a thread: one run through the lockstep graph, MAE from its bag by the analyzer."""
    from heli_sil.evaluation.analysis import read_trajectory
    from heli_sil.tools.orchestrator import RunRequest, run_graph, run_info
    bag = out_dir / "bags" / f"{controller}_{run:04d}"
    if bag.exists():
        shutil.rmtree(bag)  # an unfinished bag from an interrupted run: redo it
    bag.parent.mkdir(parents=True, exist_ok=True)
    req = RunRequest(controller=controller, mode="lockstep", seed=seed,
                     scenario_file=Path(settings.scenario_file), bag_dir=bag,
                     duration_s=settings.duration_s, domain_id=None,
                     run_info=run_info(loaded, seed, controller=controller, mode="lockstep",
                                       montecarlo_run=run),
                     overrides=dict(settings.overrides))
    log = bag.parent / f"{controller}_{run:04d}.log"
    with log.open("w", encoding="utf-8") as fh:
        code = run_graph(req, out=fh, stop=stop)
    if code != 0:
        if stop.is_set():
            return None
        raise RuntimeError(f"graph run {controller} #{run} (seed {seed}) failed, see {log}")
    traj = read_trajectory(bag)
    s = loaded.scenario
    expected = s.samples_in(settings.duration_s)
    if len(traj.stamp_ns) != expected:  # a run counts only with every sample in its bag
        if stop.is_set():
            return None
        raise RuntimeError(f"graph run {controller} #{run}: bag {bag} holds "
                           f"{len(traj.stamp_ns)} of {expected} samples, see {log}")
    th, ps = traj.mae_deg()
    return {"controller": controller, "run": run, "seed": seed, "mae_theta_deg": repr(th),
            "mae_psi_deg": repr(ps)}


def run_montecarlo(settings: MonteCarloSettings, out_dir: Path, jobs: int, chunk: int = 250,
                   progress: bool = True) -> tuple[dict[str, dict[str, Stat]], list[dict]]:
    """Run (or resume) a Monte Carlo; returns the table and every run's row."""
    out_dir.mkdir(parents=True, exist_ok=True)
    meta_path, rows_path = out_dir / "montecarlo.json", out_dir / "runs.csv"
    if meta_path.exists():
        previous = json.loads(meta_path.read_text())["settings"]
        if previous != json.loads(json.dumps(asdict(settings))):
            raise ConfigError(f"{out_dir} holds a Monte Carlo with other settings "
                              f"({previous}); use another --out")
    meta_path.write_text(json.dumps({"settings": asdict(settings)}, indent=2))
    rows = _read_rows(rows_path)
    done = {(r["controller"], int(r["run"])) for r in rows}
    seeds = run_seeds(settings.seed, settings.runs)
    pending = {c: [i for i in range(settings.runs) if (c, i) not in done]
               for c in settings.controllers}
    total = settings.runs * len(settings.controllers)
    new_file = not rows_path.exists()
    with rows_path.open("a", newline="", encoding="utf-8") as fh, \
            tqdm(total=total, initial=len(done), desc="Monte Carlo", unit="run",
                 disable=not progress, file=sys.stderr, dynamic_ncols=True) as bar:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        if new_file:
            writer.writeheader()

        def record(new_rows: list[dict[str, Any]]) -> None:
            for row in new_rows:
                writer.writerow(row)
                rows.append(row)
            fh.flush()
            os.fsync(fh.fileno())
            bar.update(len(new_rows))

        if settings.through_graph:
            _run_graphs(settings, out_dir, jobs, pending, seeds, record)
        else:
            _run_in_process(settings, jobs, chunk, pending, seeds, record)
    t = table(rows, settings.controllers)
    meta = {"settings": asdict(settings),
            "table": {c: {a: asdict(s) for a, s in cols.items()} for c, cols in t.items()}}
    meta_path.write_text(json.dumps(meta, indent=2))
    return t, rows


def _run_in_process(settings: MonteCarloSettings, jobs: int, chunk: int,
                    pending: dict[str, list[int]], seeds: list[int], record: Any) -> None:
    tasks = [(c, runs[i:i + chunk]) for c, runs in pending.items()
             for i in range(0, len(runs), chunk)]
    if not tasks:
        return
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = [pool.submit(_chunk_worker, settings.scenario_file, settings.overrides, c,
                               runs, [seeds[i] for i in runs], settings.duration_s)
                   for c, runs in tasks]
        try:
            for f in _as_completed(futures):
                record(f.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _run_graphs(settings: MonteCarloSettings, out_dir: Path, jobs: int,
                pending: dict[str, list[int]], seeds: list[int], record: Any) -> None:
    loaded = load_scenario(settings.scenario_file)
    stop = threading.Event()
    todo = [(c, i) for c, runs in pending.items() for i in runs]
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = [pool.submit(_graph_worker, loaded, settings, c, i, seeds[i], out_dir, stop)
                   for c, i in todo]
        try:
            for f in _as_completed(futures):
                row = f.result()
                if row is not None:
                    record([row])
        except BaseException:
            stop.set()  # stops the running graphs cleanly; queued ones are cancelled
            for f in futures:
                f.cancel()
            raise


def _as_completed(futures: list[Future[Any]]) -> Any:
    """Like concurrent.futures.as_completed, but wakes every 0.2 s so Ctrl-C gets through."""
    remaining = set(futures)
    while remaining:
        finished, remaining = wait(remaining, timeout=0.2, return_when=FIRST_COMPLETED)
        yield from finished


def settings_for(scenario: Path | None, runs: int, controllers: tuple[str, ...], seed: int,
                 through_graph: bool, duration_s: float | None = None,
                 overrides: dict[str, Any] | None = None) -> MonteCarloSettings:
    """Settings with the scenario file's hash (so a resume notices an edited file)."""
    loaded = load_scenario(scenario)
    if runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {runs}")
    for c in controllers:
        if c not in law_names():
            raise ConfigError(f"unknown controller {c!r}; choose from {', '.join(law_names())}")
    return MonteCarloSettings(runs=runs, controllers=controllers, seed=seed,
                              through_graph=through_graph,
                              scenario_file=str(loaded.path.resolve()),
                              scenario_sha256=_file_sha256(loaded.path), duration_s=duration_s,
                              overrides=tuple(sorted((overrides or {}).items())))
