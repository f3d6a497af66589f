"""Evaluation subcommands: ``analyze``, ``montecarlo``, ``calibrate``, ``report``, ``paper``."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from heli_core.config import ConfigError
from heli_core.law import law_names
from heli_sil.evaluation.study import TooManyFailures
from heli_sil.tools.cli.common import (
    add_scenario_arg,
    load,
    mae_line,
    nonnegative_int,
    parameter_set_override,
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
    settings = settings_for(loaded.path, runs, ("pid", "nnpd"), seed, False, duration_s)
    engine = InProcessPool(jobs)
    table, _ = run_montecarlo(settings, out / "montecarlo", engine, progress=progress)
    print(format_table(table))
    tables = {loaded.scenario.name: table}
    descriptions = {loaded.scenario.name: loaded.scenario.description}
    if "paper_calibrated" in builtin_scenarios() and loaded.scenario.name != "paper_calibrated":
        calibrated = load_scenario("paper_calibrated")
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
    # defers Numba, SciPy and mcap
    from heli_core.simulate import simulate
    from heli_sil.evaluation.analysis import read_trajectory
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
        for name, bag in zip(("pid", "nnpd"), args.bags, strict=True):
            series[name], sources[name] = read_trajectory(bag), f"bag {bag}"
            for note in series[name].notes:
                print(f"warning: {bag}: {note}", file=sys.stderr)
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


def cmd_analyze(args: argparse.Namespace) -> int:
    """MAE of each bag (offline, MCAP readers only).

    Exit 2 if a bag could not be read (a user error: not a bag, empty, unreadable), else 1
    if a run ended in a fault, else 0.
    """
    import json

    from heli_sil.evaluation.analysis import analyze_bag, format_table  # defers mcap
    reports = [analyze_bag(b) for b in args.bags]
    if args.json:
        print(json.dumps([r.as_dict() for r in reports], indent=2))
    else:
        print(format_table(reports))
    # a bag that could not be read, or whose run ended in a fault, is not a valid result
    if any(r.error is not None for r in reports):
        return 2
    return 1 if any(r.faults for r in reports) else 0


def cmd_montecarlo(args: argparse.Namespace) -> int:
    """N runs per controller; the table of mean +- std MAE, per-run results with seeds."""
    import shlex

    # defers Numba and SciPy
    from heli_sil.evaluation.montecarlo import failed, format_table, run_montecarlo, settings_for
    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    commands, labels = args.controller_cmd or [], args.label or []
    if len(commands) != len(labels):
        raise ConfigError(f"give one --label per --controller-cmd (got {len(commands)} "
                          f"command(s), {len(labels)} label(s))")
    if len(set(labels)) != len(labels):
        raise ConfigError(f"--label names must differ, got {labels}")
    try:
        external = {label: shlex.split(cmd) for label, cmd in zip(labels, commands, strict=True)}
    except ValueError as err:
        raise ConfigError(f"--controller-cmd: {err}") from None
    settings = settings_for(args.scenario, args.runs, controllers, args.seed, args.through_graph,
                            args.duration, external=external,
                            overrides=parameter_set_override(args) or None)
    out = args.out or Path("results") / (
        f"montecarlo_{'graph' if args.through_graph else 'inprocess'}_n{args.runs}"
        f"_seed{args.seed}")
    jobs = args.jobs or (os.cpu_count() or 1)
    start = time.perf_counter()
    from heli_sil.tools.engines import EngineKind, make_engine  # defers Numba, SciPy and mcap
    engine = make_engine(EngineKind.choose(args.engine, args.through_graph, args.cluster), jobs,
                         cluster=args.cluster)
    if args.max_failures is not None and args.max_failures < 0:
        raise ConfigError(f"--max-failures must be >= 0, got {args.max_failures}")
    studies: list[Any] = []
    try:
        t, rows = run_montecarlo(settings, out, engine, progress=not args.no_progress,
                                 max_failures=args.max_failures,
                                 study_out=studies)
    except TooManyFailures as err:  # not a user error: the study ran, and stopped (exit 1)
        print(f"heli-sil: {err}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - start
    failures = failed(rows, settings.controllers)
    print(format_table(t, failures if any(failures.values()) else None))
    for row in rows:
        if row.get("failure"):
            print(f"failed: {row['controller']} run {row['run']} (seed {row['seed']}): "
                  f"{row['failure']}")
    if studies and studies[0].faults:
        print(studies[0].summary())
    print(f"{len(rows)} runs in {out} (runs.csv, montecarlo.json); {wall:.1f} s wall this time")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """The calibration study against the paper's Table 1 means (heli_sil.evaluation.calibrate)."""
    # defers Numba and SciPy
    from heli_sil.evaluation.calibrate import CalibrationSettings, run_calibration
    from heli_sil.evaluation.calibrate_report import write_calibration
    loaded = load(args)
    counts = ("oat_runs", "plants", "shapes", "pid_variants", "nnpd_variants", "screen_runs",
              "refine_best", "refine_shapes", "confirm_best", "confirm_runs")
    for name in counts:
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 1")
    if min(args.screen_runs, args.confirm_runs, args.oat_runs) < 2:
        raise ConfigError("--oat-runs, --screen-runs and --confirm-runs must be >= 2 (a spread "
                          "needs two)")
    settings = CalibrationSettings(scenario_file=str(loaded.path.resolve()), seed=args.seed,
                                   duration_s=args.duration,
                                   **{n: getattr(args, n) for n in counts})
    out = args.out or Path("results") / f"calibration_seed{args.seed}"
    start = time.perf_counter()
    result = run_calibration(settings, args.jobs or (os.cpu_count() or 1),
                             progress=not args.no_progress)
    md = write_calibration(result, out)
    if args.write_scenario is not None:
        # defers Numba and SciPy
        from heli_sil.evaluation.calibrate_report import calibrated_scenario_yaml
        args.write_scenario.write_text(calibrated_scenario_yaml(loaded, result), encoding="utf-8")
        args.write_scenario.with_suffix(".md").write_text(md.read_text(encoding="utf-8"),
                                                          encoding="utf-8")
        print(f"scenario written to {args.write_scenario} (and the study beside it, .md)")
    print(md.read_text(encoding="utf-8"))
    print(f"calibration written to {md} and {md.with_suffix('.json')} "
          f"({time.perf_counter() - start:.0f} s wall)")
    best = result["best"][0]
    print(mae_line(*best["means"]["nnpd"]))  # the closest reading's NNPD, as runners end
    return 0


def add_parsers(sub: Any) -> None:
    """Register analyze, montecarlo, calibrate, paper and report."""
    ana = sub.add_parser("analyze", help="MAE of recorded bags, offline (no ROS graph)")
    ana.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                     help="bag directories (rosbag2 layout) or .mcap files")
    ana.add_argument("--json", action="store_true", help="machine-readable output")
    ana.set_defaults(func=cmd_analyze)

    mc = sub.add_parser("montecarlo", help="the paper's Monte Carlo (resumable)")
    mc.add_argument("--runs", type=int, required=True, metavar="N", help="runs per controller")
    mc.add_argument("--controllers", default="pid,nnpd", help="comma-separated (default pid,nnpd)")
    mc.add_argument("--seed", type=nonnegative_int, default=0,
                    help="seed S; run i uses the i-th seed spawned from S (default 0)")
    mc.add_argument("--through-graph", action="store_true",
                    help="every run through the lockstep ROS graph, recorded, MAE from the bags")
    mc.add_argument("--jobs", type=int, default=None, metavar="J",
                    help="parallel workers (graphs on separate domains); default: CPU count")
    mc.add_argument("--duration", type=positive_float, default=None, metavar="S")
    mc.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="results directory (default results/montecarlo_<mode>_n<N>_seed<S>); "
                         "re-running with the same settings resumes")
    mc.add_argument("--no-progress", action="store_true", help="no progress bar")
    mc.add_argument("--cluster", default=None, metavar="tcp://HOST:PORT",
                    help="run on this Dask scheduler's workers (start each with --nthreads 1; "
                         "README, 'Monte Carlo on a cluster'); default: through the graph, a "
                         "local Dask cluster of --jobs workers")
    mc.add_argument("--engine", choices=("dask", "pool"), default=None,
                    help="dask (default through the graph, or with --cluster) or pool (this "
                         "machine's processes; the default in-process): the same rows")
    mc.add_argument("--max-failures", type=int, default=None, metavar="N",
                    help="stop the study once more than N runs have failed for our graph's "
                         "faults (a process of the graph died in the run and in its retry on "
                         "a fresh graph); default: 2 %% of the runs, at least 2")
    mc.add_argument("--controller-cmd", action="append", metavar="CMD",
                    help="a user's controller node, run as the active controller of every run "
                         "(with --through-graph; repeatable, each with a --label; "
                         "docs/controller_contract.md)")
    mc.add_argument("--label", action="append", metavar="NAME",
                    help="the name of the --controller-cmd at the same position, in the rows "
                         "and the tables")
    add_scenario_arg(mc)
    mc.set_defaults(func=cmd_montecarlo)

    cal = sub.add_parser("calibrate", help="calibration study: the readings of the open "
                         "choices closest to the paper's Table 1 means (in-process Monte Carlo)")
    add_scenario_arg(cal)
    cal.add_argument("--seed", type=nonnegative_int, default=0)
    cal.add_argument("--oat-runs", type=int, default=16, metavar="N",
                     help="seeds per row of the one-at-a-time table (16)")
    cal.add_argument("--plants", type=int, default=16, metavar="N",
                     help="combinations of the shared discrete choices drawn (16)")
    cal.add_argument("--shapes", type=int, default=16, metavar="N",
                     help="reference shapes per combination (16)")
    cal.add_argument("--pid-variants", type=int, default=4, metavar="N",
                     help="PID variants (rate estimate, feed-forward) per combination (4)")
    cal.add_argument("--nnpd-variants", type=int, default=8, metavar="N",
                     help="NNPD variants (rate estimate, mapping, NN choices) per "
                          "combination (8)")
    cal.add_argument("--screen-runs", type=int, default=4, metavar="N",
                     help="seeds per reading while screening and refining (4)")
    cal.add_argument("--refine-best", type=int, default=4, metavar="N",
                     help="readings refined (4)")
    cal.add_argument("--refine-shapes", type=int, default=16, metavar="N",
                     help="perturbed shapes around each refined reading (16)")
    cal.add_argument("--confirm-best", type=int, default=5, metavar="N",
                     help="best distinct readings confirmed (5)")
    cal.add_argument("--confirm-runs", type=int, default=100, metavar="N",
                     help="seeds per confirmed reading (100)")
    cal.add_argument("--duration", type=positive_float, default=None, metavar="S")
    cal.add_argument("--jobs", type=int, default=None, metavar="J")
    cal.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="default results/calibration_seed<S>")
    cal.add_argument("--write-scenario", type=Path, default=None, metavar="FILE",
                     help="write the closest reading as a scenario file (paper_calibrated), "
                          "and the study beside it (FILE with .md)")
    cal.add_argument("--no-progress", action="store_true")
    cal.set_defaults(func=cmd_calibrate)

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
                     help="default results/report_n<N>_seed<S>")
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
