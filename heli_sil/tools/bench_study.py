"""``heli-sil bench study``: a soak of a through-graph study in one graph that stays up.

N runs (the controllers alternating, seeds as a study's) through a tools.graph_runner
GraphRunner in this process, as a graph worker does them: reset, run, drain, close the bag,
its row from the bag. Reported: throughput over time (runs per minute per tenth of the runs),
each node's RSS at the start and the end of every graph, this process's RSS, descriptors and
threads from the first run to the last, and the retries. A benchmark, not a test: the goal is
500 runs with no retry, throughput steady within 10 % from the first tenth to the last, and no
growth of the process's memory or descriptors beyond noise.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import psutil

from heli_core.seeding import run_seeds
from heli_sil.evaluation.montecarlo import settings_for
from heli_sil.evaluation.study import Fault
from heli_sil.tools.graph_runner import GraphRunner


def _rss_mb(pid: int) -> float:
    """A process's resident set size in MB (-1: gone)."""
    try:
        return float(psutil.Process(pid).memory_info().rss) / 2**20
    except psutil.Error:
        return -1.0


def _own() -> dict[str, float]:
    me = psutil.Process()
    return {"rss_mb": _rss_mb(me.pid), "threads": me.num_threads(), "fds": me.num_fds()}


def _graph_rss(graph: Any) -> dict[str, float]:
    """{process: RSS in MB} of a graph's nodes and its fork server."""
    rss = {n.name: _rss_mb(n.process.pid) for n in graph.graph.nodes
           if n.process is not None}
    forks = getattr(graph.graph, "_forks", None)
    if forks is not None:
        rss["fork server"] = _rss_mb(forks.process.pid)
    return rss


def bench_study(runs: int, duration_s: float | None, controllers: tuple[str, ...] = ("nnpd",
                                                                                      "pid")
                ) -> str:
    """Run the soak; its report as text."""
    settings = settings_for(None, runs, controllers, 0, True, duration_s)
    seeds = run_seeds(settings.seed, runs)
    faults: list[Fault] = []
    graphs: list[dict[str, dict[str, float]]] = []
    times: list[float] = []
    own: list[dict[str, float]] = []
    failed = 0
    with tempfile.TemporaryDirectory(prefix="heli-sil-bench-study-") as tmp_dir, \
            (Path(tmp_dir) / "graph.log").open("w") as log:
        runner = GraphRunner(settings.scenario_file, log, faults.append)

        clock = {"start": time.monotonic(), "up_s": 0.0}

        def on_graph(event: str, graph: Any) -> None:
            if event == "start":
                if not graphs:  # throughput counts from the first graph's being up
                    clock["up_s"] = time.monotonic() - clock["start"]
                    clock["start"] = time.monotonic()
                graphs.append({"start": _graph_rss(graph)})
            else:
                graphs[-1]["end"] = _graph_rss(graph)
        runner.on_graph = on_graph
        try:
            for run in range(runs):
                controller = controllers[run % len(controllers)]
                bag = Path(tmp_dir) / f"{controller}_{run:04d}"
                row = runner.run(settings, controller, run, seeds[run], bag)
                failed += bool(row is None or row.get("failure"))
                shutil.rmtree(bag, ignore_errors=True)
                times.append(time.monotonic() - clock["start"])
                if run in (0, runs - 1) or (run + 1) % max(1, runs // 10) == 0:
                    own.append({"run": run + 1, **_own()})
                if (run + 1) % max(1, runs // 20) == 0:
                    print(f"bench study: {run + 1}/{runs} runs, {times[-1]:.0f} s",
                          file=sys.stderr, flush=True)
        finally:
            runner.close()
    return _report(runs, settings.duration_s, times, own, graphs, faults, failed,
                   clock["up_s"])


def _report(runs: int, duration_s: float | None, times: list[float],
            own: list[dict[str, float]], graphs: list[dict[str, dict[str, float]]],
            faults: list[Fault], failed: int, up_s: float) -> str:
    tenth = max(1, runs // 10)
    blocks = []
    for i in range(0, runs, tenth):
        end = min(runs, i + tenth)
        began = times[i - 1] if i else 0.0
        blocks.append((i + 1, end, (end - i) / (times[end - 1] - began) * 60))
    lines = [f"bench study: {runs} runs of {duration_s or 'the scenario'} s in one graph that "
             f"stays up (lockstep): the graph up in {up_s:.1f} s, then {times[-1]:.0f} s "
             f"wall, {runs / times[-1] * 60:.1f} runs/min"]
    lines.append("throughput (runs/min) by tenth: " + ", ".join(
        f"{a}-{b}: {rate:.1f}" for a, b, rate in blocks))
    if len(blocks) > 1:
        lines.append(f"last tenth / first tenth: {blocks[-1][2] / blocks[0][2]:.3f}")
    lines.append("study process (run: RSS MB, fds, threads): " + "; ".join(
        f"{o['run']:.0f}: {o['rss_mb']:.1f}, {o['fds']:.0f}, {o['threads']:.0f}" for o in own))
    for k, g in enumerate(graphs, start=1):
        names = sorted(g["start"])
        lines.append(f"graph {k} RSS MB (start -> end): " + ", ".join(
            f"{n} {g['start'][n]:.0f} -> {g.get('end', {}).get(n, float('nan')):.0f}"
            for n in names))
    lines.append(f"retries: {len(faults)}; failed runs: {failed}")
    lines += [f"  {f.line()}" for f in faults]
    return "\n".join(lines)
