"""Evaluation subcommands: ``analyze``, ``report``, ``paper`` (the studies: cli.studies)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

from heli_core.config import ConfigError
from heli_core.law import law_names
from heli_sil.tools.cli.common import (
    add_scenario_arg,
    load,
    mae_line,
    nonnegative_int,
    positive_float,
)

if TYPE_CHECKING:  # the model is imported where it is used (cli.common)
    from heli_core.scenario import LoadedScenario


def _report(loaded: LoadedScenario, out: Path, runs: int, seed: int, jobs: int,
            series: dict[str, Any], sources: dict[str, str], with_sensitivity: bool,
            sensitivity_runs: int, progress: bool, duration_s: float | None = None) -> Path:
    """Monte Carlo (in-process), optional sensitivity, and the report files under ``out``.

    Table 1 is also computed for the shipped ``paper_calibrated`` scenario, when there is one,
    and both are set beside the paper's means (``table1_vs_paper.md``).
    """
    # defers Numba, SciPy and matplotlib
    from heli_core.scenario import builtin_scenarios, load_scenario
    from heli_sil.evaluation.montecarlo import format_table, run_montecarlo, settings_for
    from heli_sil.evaluation.report import sensitivity, write_report
    from heli_sil.tools.inprocess import InProcessPool
    # one pool of worker processes for every study of the report (the scenarios' Monte
    # Carlos and up to 21 sensitivity variations), each worker importing Numba once
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        engine = InProcessPool(jobs, executor=pool)
        settings = settings_for(loaded.path, runs, ("pid", "nnpd"), seed, False, duration_s)
        table, _ = run_montecarlo(settings, out / "montecarlo", engine, progress=progress)
        print(format_table(table))
        tables = {loaded.scenario.name: table}
        descriptions = {loaded.scenario.name: loaded.scenario.description}
        if (other := "paper_calibrated") in builtin_scenarios() and loaded.scenario.name != other:
            calibrated = load_scenario(other)
            table_c, _ = run_montecarlo(settings_for(calibrated.path, runs, ("pid", "nnpd"), seed,
                                                     False, duration_s),
                                        out / "montecarlo_paper_calibrated", engine,
                                        progress=progress)
            tables[calibrated.scenario.name] = table_c
            descriptions[calibrated.scenario.name] = calibrated.scenario.description
        rows = (sensitivity(loaded, sensitivity_runs, seed, out / "sensitivity", engine, progress,
                            duration_s) if with_sensitivity else None)
    return write_report(out / "report", loaded, table, f"in-process, {runs} runs", seed,
                        series, sources, rows, sensitivity_runs, tables, descriptions)


def cmd_report(args: argparse.Namespace) -> int:
    """Table 1 from an in-process Monte Carlo, figures of one run per controller, assumptions."""
    from heli_core.simulate import simulate  # defers Numba and SciPy
    if args.montecarlo is not None:  # the report of a Monte Carlo done already (any controller)
        # defers Numba, SciPy and matplotlib
        from heli_sil.evaluation.report import write_comparison_report
        report = write_comparison_report(args.montecarlo, args.out or args.montecarlo / "report")
        print((report.parent / "table1.md").read_text(encoding="utf-8"))
        print((report.parent / "paired.md").read_text(encoding="utf-8"))
        print(f"report: {report}")
        return 0
    loaded = load(args)
    out = args.out or Path("results") / f"report_n{args.runs}_seed{args.seed}"
    series: dict[str, Any] = {}
    sources: dict[str, str] = {}
    if args.bags:
        from heli_sil.evaluation.bag_labels import pid_and_nnpd  # defers mcap
        labels, notes = pid_and_nnpd(args.bags)  # by what each bag records, not its place
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
        for name, label in labels.items():
            assert label.trajectory is not None
            series[name] = label.trajectory
            sources[name] = f"bag {label.path} ({label.describe()}; from {label.read_from})"
            for note in series[name].notes:
                print(f"warning: {label.path}: {note}", file=sys.stderr)
    else:
        for kind in law_names():
            series[kind] = simulate(loaded, kind, duration_s=args.duration)
            sources[kind] = f"in-process, seed {loaded.scenario.seed}"
    report = _report(loaded, out, args.runs, args.seed, args.jobs or (os.cpu_count() or 1),
                     series, sources, args.sensitivity, args.sensitivity_runs,
                     not args.no_progress, args.duration)
    print(f"report: {report}")
    return 0


def cmd_paper(args: argparse.Namespace) -> int:
    """The main job: both controllers through the graph (or in-process), then the report."""
    loaded = load(args)
    seed = loaded.scenario.seed if args.seed is None else args.seed
    name = f"{time.strftime('%Y%m%d-%H%M%S')}_paper_seed{seed}"
    out_dir = args.out or Path("results") / name
    bag_dir = None if args.in_process else (args.out / "bags" if args.out else Path("bags") / name)
    for d in (out_dir, bag_dir):
        if d is not None and d.exists():
            raise ConfigError(f"{d} exists already, not overwriting")
    runs = (_paper_in_process(loaded, seed, args.duration) if bag_dir is None
            else _paper_through_graph(loaded, seed, bag_dir, args.duration))
    if isinstance(runs, int):
        return runs  # a graph run failed (said): its exit code
    series, sources, lines = runs
    report = _report(loaded, out_dir, args.runs, seed, os.cpu_count() or 1, series, sources,
                     not args.no_sensitivity, args.sensitivity_runs, not args.no_progress,
                     args.duration)
    print((report.parent / "table1_vs_paper.md").read_text(encoding="utf-8"))
    written = sorted(p.name + ("/" if p.is_dir() else "") for p in report.parent.iterdir())
    print(f"report written under {report.parent} ({', '.join(written)})")
    print("\n".join(lines))
    print(mae_line(*series["nnpd"].mae_deg()))  # runners' last line: the NNPD
    return 0


PaperRuns = tuple[dict[str, Any], dict[str, str], list[str]]  # series, sources, MAE lines


def _paper_in_process(loaded: LoadedScenario, seed: int, duration_s: float | None
                      ) -> PaperRuns:
    """Both controllers' closed loops without ROS (the figures' runs)."""
    # defers Numba and SciPy
    from heli_core.design import design
    from heli_core.simulate import simulate
    gains = design(loaded)
    series: dict[str, Any] = {}
    sources: dict[str, str] = {}
    lines = []
    for kind in law_names():
        start = time.perf_counter()
        series[kind] = simulate(loaded, kind, seed=seed, duration_s=duration_s, gains=gains)
        wall = time.perf_counter() - start
        sources[kind] = f"in-process, seed {seed}"
        lines.append(f"{kind:<5} (in-process, {wall:.1f} s wall) "
                     + mae_line(*series[kind].mae_deg()))
        print(lines[-1], flush=True)
    return series, sources, lines


def _paper_through_graph(loaded: LoadedScenario, seed: int, bag_dir: Path,
                         duration_s: float | None) -> PaperRuns | int:
    """Both controllers through the lockstep graph, a bag each (a run failed: its exit code)."""
    # defers Numba, SciPy and mcap
    from heli_sil.evaluation.analysis import read_trajectory
    from heli_sil.tools.orchestrator import RunRequest, run_graph, run_info
    bag_dir.mkdir(parents=True)
    series: dict[str, Any] = {}
    sources: dict[str, str] = {}
    lines = []
    for kind in law_names():
        bag, log = bag_dir / kind, bag_dir / f"{kind}.log"
        req = RunRequest(controller=kind, mode="lockstep", seed=seed,
                         scenario_file=loaded.path.resolve(), bag_dir=bag.resolve(),
                         duration_s=duration_s, domain_id=None,
                         run_info=run_info(loaded, seed, controller=kind, mode="lockstep",
                                           duration_s=duration_s or loaded.scenario.duration_s))
        start = time.perf_counter()
        with log.open("w", encoding="utf-8") as fh:
            code = run_graph(req, out=fh)
        wall = time.perf_counter() - start
        if code != 0:
            tail = log.read_text(encoding="utf-8").splitlines()[-15:]
            print("\n".join(tail), file=sys.stderr)
            print(f"heli-sil: the {kind} graph run failed (exit {code}); log: {log}",
                  file=sys.stderr)
            return code
        series[kind] = read_trajectory(bag)
        sources[kind] = f"graph (lockstep), seed {seed}, bag {bag}"
        lines.append(f"{kind:<5} (graph, {wall:.1f} s wall, bag {bag}) "
                     + mae_line(*series[kind].mae_deg()))
        print(lines[-1], flush=True)
    return series, sources, lines


def _bags_in(paths: list[Path]) -> list[Path]:
    """The bags given, a directory of bags (``bags/``, a run's parent) opened into its bags.

    A directory with neither metadata.yaml nor an .mcap of its own, but bags below it, is a
    parent, not an unfinished bag (issue 38): each bag found is analysed, and that is said.
    """
    out: list[Path] = []
    for path in paths:
        own = path.is_dir() and ((path / "metadata.yaml").exists() or any(path.glob("*.mcap")))
        found = [] if own or not path.is_dir() else sorted(
            {m.parent for pattern in ("*/metadata.yaml", "*/*.mcap", "*/*/metadata.yaml",
                                      "*/*/*.mcap") for m in path.glob(pattern)})
        if found:
            print(f"{path}: a directory of {len(found)} bags, each analysed: "
                  + ", ".join(str(b.relative_to(path)) for b in found), file=sys.stderr)
        out.extend(found or [path])
    return out


def cmd_analyze(args: argparse.Namespace) -> int:
    """MAE of each bag (offline, MCAP readers only).

    Exit 2 if a bag could not be read (a user error: not a bag, empty, unreadable), else 1
    if a run ended in a fault, else 0.
    """
    import json

    # defers mcap
    from heli_sil.evaluation.analysis import analyze_bag
    from heli_sil.evaluation.bag_table import format_table
    reports = [analyze_bag(b) for b in _bags_in(args.bags)]
    if args.json:
        print(json.dumps([r.as_dict() for r in reports], indent=2))
    else:
        print(format_table(reports))
    # a bag that could not be read, or whose run ended in a fault, is not a valid result
    if any(r.error is not None for r in reports):
        return 2
    return 1 if any(r.faults for r in reports) else 0


def add_parsers(sub: Any) -> None:
    """Register analyze, paper and report."""
    ana = sub.add_parser("analyze", help="MAE of recorded bags, offline (no ROS graph)")
    ana.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                     help="bag directories (rosbag2 layout) or .mcap files")
    ana.add_argument("--json", action="store_true", help="machine-readable output")
    ana.set_defaults(func=cmd_analyze)

    paper = sub.add_parser("paper", help="the main job: the paper scenario for both "
                           "controllers through the graph (one bag each)")
    add_scenario_arg(paper)
    paper.add_argument("--seed", type=nonnegative_int, default=None)
    paper.add_argument("--in-process", action="store_true",
                       help="run the figures' closed loops in-process instead (no ROS, no "
                            "bags); the same report")
    paper.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="one directory for bags, Monte Carlo and report (default: bags "
                            "in bags/<time>_paper_seed<N>, the rest in results/<same>)")
    paper.add_argument("--runs", type=int, default=500, metavar="N",
                       help="Monte Carlo runs per controller for Table 1 (default 500)")
    paper.add_argument("--no-sensitivity", action="store_true")
    paper.add_argument("--sensitivity-runs", type=int, default=20, metavar="N")
    paper.add_argument("--duration", type=positive_float, default=None, metavar="S",
                       help="simulated seconds per run (default: the scenario's 40 s)")
    paper.add_argument("--no-progress", action="store_true")

    rep = sub.add_parser("report", help="Table 1, figures 4-7, assumptions (and sensitivity)")
    add_scenario_arg(rep)
    rep.add_argument("--runs", type=int, default=500, metavar="N",
                     help="Monte Carlo runs per controller (default 500)")
    rep.add_argument("--seed", type=nonnegative_int, default=0)
    rep.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="the study's directory: the report goes into DIR/report/, the Monte "
                          "Carlo's rows beside it (default: results/report_n<N>_seed<S>)")
    rep.add_argument("--montecarlo", type=Path, default=None, metavar="DIR",
                     help="report this Monte Carlo (heli-sil montecarlo --out DIR; any "
                          "controllers, yours too): Table 1, paired differences against the "
                          "PID and the NNPD, figures; default --out DIR/report")
    rep.add_argument("--bags", type=Path, nargs=2, metavar=("PID_BAG", "NNPD_BAG"),
                     help="draw the figures from these bags (default: in-process runs)")
    rep.add_argument("--sensitivity", action="store_true",
                     help="add the table of how the MAE moves with each open choice")
    rep.add_argument("--sensitivity-runs", type=int, default=20, metavar="N",
                     help="runs per controller and point (default 20)")
    rep.add_argument("--jobs", type=int, default=None, metavar="J")
    rep.add_argument("--duration", type=positive_float, default=None, metavar="S",
                     help="simulated seconds per run (default: the scenario's)")
    rep.add_argument("--no-progress", action="store_true")
    rep.set_defaults(func=cmd_report)
    paper.set_defaults(func=cmd_paper)
