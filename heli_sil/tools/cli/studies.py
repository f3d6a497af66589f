"""Study subcommands: ``montecarlo`` (the paper's, resumable) and ``calibrate`` (Table 1)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from heli_core.config import ConfigError
from heli_sil.evaluation.study import TooManyFailures
from heli_sil.tools.cli.common import (
    add_param_arg,
    add_scenario_arg,
    load,
    mae_line,
    nonnegative_int,
    parameter_set_override,
    positive_float,
    scenario_params,
)

# the calibration study's counts: (default, what), the defaults those of
# evaluation.calibrate.CalibrationSettings (tests/test_calibrate.py checks; importing it here
# would load SciPy for every command)
CALIBRATION_COUNTS = {
    "oat_runs": (16, "seeds per row of the one-at-a-time table"),
    "plants": (16, "combinations of the shared discrete choices drawn"),
    "shapes": (16, "reference shapes per combination"),
    "pid_variants": (4, "PID variants (rate estimate, feed-forward) per combination"),
    "nnpd_variants": (8, "NNPD variants (rate estimate, mapping, NN choices) per combination"),
    "screen_runs": (4, "seeds per reading while screening and refining"),
    "refine_best": (4, "readings refined"),
    "refine_shapes": (16, "perturbed shapes around each refined reading"),
    "confirm_best": (5, "best distinct readings confirmed"),
    "confirm_runs": (100, "seeds per confirmed reading"),
}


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
    # an unknown --param name is refused here; the rules are checked with the overrides
    overrides = {**parameter_set_override(args), **scenario_params(
        args, load(args, check=False, graph=args.through_graph))}
    settings = settings_for(args.scenario, args.runs, controllers, args.seed, args.through_graph,
                            args.duration, external=external, overrides=overrides or None)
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
    counts = tuple(CALIBRATION_COUNTS)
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
    with ProcessPoolExecutor(max_workers=max(1, args.jobs or (os.cpu_count() or 1))) as pool:
        result = run_calibration(settings, pool, progress=not args.no_progress)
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
    """Register montecarlo and calibrate."""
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
    add_param_arg(mc)
    mc.set_defaults(func=cmd_montecarlo)

    cal = sub.add_parser("calibrate", help="calibration study: the readings of the open "
                         "choices closest to the paper's Table 1 means (in-process Monte Carlo)")
    add_scenario_arg(cal)
    cal.add_argument("--seed", type=nonnegative_int, default=0)
    for name, (default, what) in CALIBRATION_COUNTS.items():
        cal.add_argument(f"--{name.replace('_', '-')}", type=int, default=default, metavar="N",
                         help=f"{what} ({default})")
    cal.add_argument("--duration", type=positive_float, default=None, metavar="S")
    cal.add_argument("--jobs", type=int, default=None, metavar="J")
    cal.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="default results/calibration_seed<S>")
    cal.add_argument("--write-scenario", type=Path, default=None, metavar="FILE",
                     help="write the closest reading as a scenario file (paper_calibrated), "
                          "and the study beside it (FILE with .md)")
    cal.add_argument("--no-progress", action="store_true")
    cal.set_defaults(func=cmd_calibrate)
