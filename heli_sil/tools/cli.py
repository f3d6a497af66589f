"""``heli-sil``: the project's command-line tool.

Runners print ``mae_theta_deg=<x> mae_psi_deg=<y>`` as their last line (the project's
contract with scripts and checks).
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from heli_core.config import ConfigError, flatten
from heli_core.design import design
from heli_core.law import law_names
from heli_core.lqr import STATE_NAMES
from heli_core.scenario import LoadedScenario, load_scenario, with_overrides
from heli_core.simulate import simulate
from heli_sil.contract.graph import CONTROLLERS


def mae_line(theta_deg: float, psi_deg: float) -> str:
    """The runners' closing line."""
    return f"mae_theta_deg={theta_deg:.6f} mae_psi_deg={psi_deg:.6f}"


def _nonnegative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    value = float(text)
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _domain_id(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 232:
        raise argparse.ArgumentTypeError(f"a ROS domain id is 0..232, got {value}")
    return value


def _parameter(text: str) -> tuple[str, object]:
    name, sep, value = text.partition("=")
    if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.]*", name):
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name, yaml.safe_load(value)
    except yaml.YAMLError as err:
        raise argparse.ArgumentTypeError(f"{name}: value is not YAML: {err}") from err


def _add_scenario_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario YAML file (default: the paper's, "
                   "heli_core/data/scenarios/paper.yaml)")


def cmd_scenario_show(args: argparse.Namespace) -> int:
    """Print a scenario's settings, the reasons for its open choices and derived numbers."""
    loaded = load_scenario(args.scenario, check=False)
    s, p = loaded.scenario, loaded.parameters.params
    print(f"scenario: {s.name}  ({loaded.path})")
    print(f"parameter set: {loaded.parameters.name}")
    print("\nopen choices and their reasons:")
    for key, reason in loaded.reasons.items():
        print(f"  {key}: {reason}")
    before, after = loaded.hover_volts()
    print("\nderived:")
    print(f"  imbalance m_h La - m_w Lw: {p.imbalance_kg_m:+.5f} kg m "
          f"({'body' if p.imbalance_kg_m > 0 else 'counterweight'}-heavy)")
    rest_deg, rest_note = loaded.rest_angle_deg()
    print(f"  rest angle at 0 V: {rest_deg:+.2f} deg ({rest_note}; lower stop "
          f"{p.elevation_rest_deg:+.2f} deg)")
    print(f"  stops: elevation {p.elevation_rest_deg:+.1f} to {p.elevation_upper_stop_deg:+.1f} "
          f"deg, roll +-{p.roll_stop_deg:.1f} deg, travel none")
    print(f"  mass step: {loaded.added_mass_kg():.5f} kg ({loaded.added_mass_kg() * 1000:.2f} g) "
          f"at point C at t = {s.mass_step.time_s} s ({s.mass_step.interpretation.value}, "
          f"{s.mass_step.value})")
    print(f"  hover voltage per motor: before {before:+.3f} V, after {after:+.3f} V "
          f"(saturation +-{s.saturation_volts} V)")
    print(f"  actuation authority at saturation: {p.authority_n_m(s.saturation_volts):.3f} N m")
    je, jp, jt = p.inertias_kg_m2
    print(f"  inertias at level: elevation {je:.4f}, roll {jp:.4f}, travel {jt:.4f} kg m^2")
    print(f"  disturbance std: {s.disturbance.std_n_m:.4f} N m per axis, clipped at "
          f"{s.disturbance.bound_sigmas * s.disturbance.std_n_m:.4f}")
    print("\nphysical rules:")
    broken = False
    for rule, ok, text in loaded.consistency():
        print(f"  rule '{rule}': {'holds' if ok else 'BROKEN'}: {text}")
        broken = broken or not ok
    if broken:
        print("the scenario is refused")
        return 1
    d = design(loaded)
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        print(f"\nLQR gain K (rows V_front, V_rear; columns {', '.join(STATE_NAMES)}):")
        print(d.lqr.k)
        print("closed-loop poles:", d.lqr.closed_loop_poles)
    g = d.nnpd
    print("NNPD PD part from the LQR: "
          f"Lambda = {g.lambda_per_s.round(4).tolist()} 1/s, "
          f"Kd = {g.kd_n_m_s_per_rad.round(4).tolist()} N m s/rad, "
          f"Kp_phi = {g.kp_roll_volts_per_rad:.4f} V/rad, "
          f"Kd_phi = {g.kd_roll_volts_s_per_rad:.4f} V s/rad, "
          f"Kd_psi = {g.roll_ref_rad_per_rad_s:.4f} rad/(rad/s)")
    return 0


def _load(args: argparse.Namespace) -> LoadedScenario:
    return load_scenario(args.scenario)


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one closed loop in-process and print its MAE."""
    loaded = _load(args)
    kind = args.controller
    start = time.perf_counter()
    traj = simulate(loaded, kind, seed=args.seed, duration_s=args.duration)
    wall = time.perf_counter() - start
    if args.out is not None:
        traj.write_csv(args.out)
        print(f"trajectory written to {args.out}")
    print(f"controller={kind} samples={len(traj.time_s)} wall_s={wall:.2f}")
    print(mae_line(*traj.mae_deg()))
    return 0


def _report(loaded: LoadedScenario, out: Path, runs: int, seed: int, jobs: int,
            series: dict[str, Any], sources: dict[str, str], with_sensitivity: bool,
            sensitivity_runs: int, progress: bool, duration_s: float | None = None) -> Path:
    """Monte Carlo (in-process), optional sensitivity, and the report files under ``out``.

    Table 1 is also computed for the shipped ``paper_calibrated`` scenario, when there is one,
    and both are set beside the paper's means (``table1_vs_paper.md``).
    """
    from heli_core.scenario import builtin_scenarios
    from heli_sil.evaluation.montecarlo import format_table, run_montecarlo, settings_for
    from heli_sil.evaluation.report import sensitivity, write_report
    settings = settings_for(loaded.path, runs, ("pid", "nnpd"), seed, False, duration_s)
    table, _ = run_montecarlo(settings, out / "montecarlo", jobs=jobs, progress=progress)
    print(format_table(table))
    tables = {loaded.scenario.name: table}
    if "paper_calibrated" in builtin_scenarios() and loaded.scenario.name != "paper_calibrated":
        calibrated = load_scenario("paper_calibrated")
        table_c, _ = run_montecarlo(settings_for(calibrated.path, runs, ("pid", "nnpd"), seed,
                                                 False, duration_s),
                                    out / "montecarlo_paper_calibrated", jobs=jobs,
                                    progress=progress)
        tables[calibrated.scenario.name] = table_c
    rows = (sensitivity(loaded, sensitivity_runs, seed, out / "sensitivity", jobs, progress,
                        duration_s) if with_sensitivity else None)
    return write_report(out / "report", loaded, table, f"in-process, {runs} runs", seed,
                        series, sources, rows, sensitivity_runs, tables)


def cmd_report(args: argparse.Namespace) -> int:
    """Table 1 from an in-process Monte Carlo, figures of one run per controller, assumptions."""
    from heli_sil.evaluation.analysis import read_trajectory
    loaded = _load(args)
    out = args.out or Path("results") / f"report_n{args.runs}_seed{args.seed}"
    series: dict[str, Any] = {}
    sources: dict[str, str] = {}
    if args.bags:
        for name, bag in zip(("pid", "nnpd"), args.bags, strict=True):
            series[name], sources[name] = read_trajectory(bag), f"bag {bag}"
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
    """The main job: both controllers through the graph, then the report of those runs."""
    loaded = _load(args)
    seed = loaded.scenario.seed if args.seed is None else args.seed
    if args.in_process:
        gains = design(loaded)
        for kind in law_names():
            start = time.perf_counter()
            traj = simulate(loaded, kind, seed=seed, gains=gains)
            wall = time.perf_counter() - start
            print(f"{kind:<5} (in-process, {wall:.1f} s wall) {mae_line(*traj.mae_deg())}")
        print(mae_line(*traj.mae_deg()))  # the runners' last line: the paper's NNPD
        return 0
    from heli_sil.evaluation.analysis import read_trajectory
    from heli_sil.tools.orchestrator import RunRequest, run_graph, run_info

    name = f"{time.strftime('%Y%m%d-%H%M%S')}_paper_seed{seed}"
    out_dir = args.out or Path("results") / name
    bag_dir = args.out / "bags" if args.out else Path("bags") / name
    for d in (out_dir, bag_dir):
        if d.exists():
            raise ConfigError(f"{d} exists already, not overwriting")
    bag_dir.mkdir(parents=True)
    series: dict[str, Any] = {}
    sources: dict[str, str] = {}
    lines = []
    for kind in law_names():
        bag, log = bag_dir / kind, bag_dir / f"{kind}.log"
        req = RunRequest(controller=kind, mode="lockstep", seed=seed,
                         scenario_file=loaded.path.resolve(), bag_dir=bag.resolve(),
                         duration_s=None, domain_id=None,
                         run_info=run_info(loaded, seed, controller=kind, mode="lockstep"))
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
        line = f"{kind:<5} (graph, {wall:.1f} s wall, bag {bag}) " + mae_line(
            *series[kind].mae_deg())
        print(line, flush=True)
        lines.append(line)
    report = _report(loaded, out_dir, args.runs, seed, os.cpu_count() or 1, series, sources,
                     not args.no_sensitivity, args.sensitivity_runs, not args.no_progress)
    print((report.parent / "table1_vs_paper.md").read_text(encoding="utf-8"))
    print(f"report written under {report.parent} (report.md, table1.md, table1_vs_paper.md, "
          "figures/)")
    print("\n".join(lines))
    print(mae_line(*series["nnpd"].mae_deg()))  # runners' last line: the NNPD
    return 0


def default_bag_dir(controller: str, seed: int) -> Path:
    """bags/<date-time>_<controller>_seed<N> (relative to the working directory)."""
    return Path("bags") / f"{time.strftime('%Y%m%d-%H%M%S')}_{controller}_seed{seed}"


def cmd_run(args: argparse.Namespace) -> int:
    """Run the scenario through the ROS 2 graph and print the MAE computed from the bag."""
    from heli_sil.evaluation.analysis import read_trajectory
    from heli_sil.evaluation.bag import BagError
    from heli_sil.tools.orchestrator import RunRequest, run_graph, run_info

    loaded = _load(args)  # reject a bad scenario before starting any process
    seed = loaded.scenario.seed if args.seed is None else args.seed
    if (args.controller is None) == (args.controller_cmd is None):
        raise ConfigError("give exactly one of --controller and --controller-cmd")
    external = shlex.split(args.controller_cmd) if args.controller_cmd is not None else None
    if external is not None and not external:
        raise ConfigError("--controller-cmd is empty")
    controller = args.controller or "external"
    if (args.swap_at is None) != (args.swap_to is None):
        raise ConfigError("--swap-at and --swap-to go together")
    if args.swap_to is not None and args.swap_to == args.controller:
        raise ConfigError(f"--swap-to {args.swap_to} is the controller already running")
    if args.swap_to is not None and external is not None:
        raise ConfigError("--swap-to needs one of our controllers (--controller)")
    bag = args.bag if args.bag is not None else default_bag_dir(controller, seed)
    if bag.exists():
        raise ConfigError(f"bag directory {bag} exists already, not overwriting")
    overrides = dict(args.param)
    if overrides:  # validate scenario settings here, with the core's messages
        scenario_keys = set(flatten(loaded.scenario))
        with_overrides(loaded, {k: v for k, v in overrides.items() if k in scenario_keys})
    req = RunRequest(controller=controller, mode=args.mode, seed=seed, overrides=overrides,
                     scenario_file=loaded.path.resolve(), bag_dir=bag.resolve(),
                     duration_s=args.duration, domain_id=args.domain_id,
                     run_info=run_info(loaded, seed, controller=controller, mode=args.mode,
                                       controller_cmd=args.controller_cmd),
                     controller_cmd=external, swap_to=args.swap_to, swap_at_s=args.swap_at,
                     foxglove_port=args.foxglove)
    code = run_graph(req)
    if not (bag / "metadata.yaml").exists():
        print(f"heli-sil: no complete bag at {bag}", file=sys.stderr)
        return code or 1
    try:
        traj = read_trajectory(bag)
    except BagError as err:
        print(f"heli-sil: error: {err}", file=sys.stderr)
        return code or 1
    print(f"bag {bag}: {len(traj.stamp_ns)} samples")
    print(mae_line(*traj.mae_deg()))
    return code


def cmd_bench_lockstep(args: argparse.Namespace) -> int:
    """Lockstep graph speed against the plain ping-pong rate."""
    from heli_sil.tools.bench import bench_lockstep
    print(bench_lockstep(args.duration, args.round_trips))
    return 0


def params_yaml(loaded: LoadedScenario) -> str:
    """A --params-file with every node's scenario parameters (nested, as ROS 2 writes them)."""
    from heli_core.config import unflatten
    from heli_sil.contract.graph import node_parameter_values
    per_node = node_parameter_values(flatten(loaded.scenario))
    body = {node: {"ros__parameters": unflatten(values)} for node, values in per_node.items()}
    header = (f"# ROS 2 parameters of every node for scenario '{loaded.scenario.name}'.\n"
              "# Generated by `heli-sil params`; use with --ros-args --params-file FILE.\n")
    return header + yaml.dump(body, Dumper=_NoAliasDumper, sort_keys=True)


class _NoAliasDumper(yaml.SafeDumper):
    """ROS 2's parameter-file parser does not take YAML anchors and aliases."""

    def ignore_aliases(self, data: object) -> bool:
        return True


def cmd_params(args: argparse.Namespace) -> int:
    """Print (or write) the nodes' parameter file for a scenario."""
    text = params_yaml(load_scenario(args.scenario))
    if args.out is None:
        print(text, end="")
    else:
        args.out.write_text(text, encoding="utf-8")
        print(f"written {args.out}")
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    """MAE of each bag (offline, MCAP readers only).

    Exit 1 if a bag could not be analysed or its run ended in a fault.
    """
    import json

    from heli_sil.evaluation.analysis import analyze_bag, format_table
    reports = [analyze_bag(b) for b in args.bags]
    if args.json:
        print(json.dumps([r.as_dict() for r in reports], indent=2))
    else:
        print(format_table(reports))
    # a bag that could not be read, or whose run ended in a fault, is not a valid result
    return 1 if any(r.error is not None or r.faults for r in reports) else 0


def cmd_montecarlo(args: argparse.Namespace) -> int:
    """N runs per controller; the table of mean +- std MAE, per-run results with seeds."""
    from heli_sil.evaluation.montecarlo import format_table, run_montecarlo, settings_for
    controllers = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
    settings = settings_for(args.scenario, args.runs, controllers, args.seed, args.through_graph,
                            args.duration)
    out = args.out or Path("results") / (
        f"montecarlo_{'graph' if args.through_graph else 'inprocess'}_n{args.runs}"
        f"_seed{args.seed}")
    jobs = args.jobs or (os.cpu_count() or 1)
    start = time.perf_counter()
    t, rows = run_montecarlo(settings, out, jobs=jobs, progress=not args.no_progress)
    wall = time.perf_counter() - start
    print(format_table(t))
    print(f"{len(rows)} runs in {out} (runs.csv, montecarlo.json); {wall:.1f} s wall this time")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """The calibration study against the paper's Table 1 means (heli_sil.evaluation.calibrate)."""
    from heli_sil.evaluation.calibrate import (
        CalibrationSettings,
        run_calibration,
        write_calibration,
    )
    loaded = _load(args)
    for name in ("shapes", "screen_runs", "confirm_runs", "refine_best", "confirm_best"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 1")
    if args.screen_runs < 2 or args.confirm_runs < 2:
        raise ConfigError("--screen-runs and --confirm-runs must be >= 2 (a spread needs two)")
    settings = CalibrationSettings(
        scenario_file=str(loaded.path.resolve()), seed=args.seed, shapes=args.shapes,
        screen_runs=args.screen_runs, refine_best=args.refine_best,
        refine_shapes=args.refine_shapes, confirm_best=args.confirm_best,
        confirm_runs=args.confirm_runs, duration_s=args.duration)
    out = args.out or Path("results") / f"calibration_seed{args.seed}"
    start = time.perf_counter()
    result = run_calibration(settings, args.jobs or (os.cpu_count() or 1),
                             progress=not args.no_progress)
    md = write_calibration(result, out)
    print(md.read_text(encoding="utf-8"))
    print(f"calibration written to {md} and {md.with_suffix('.json')} "
          f"({time.perf_counter() - start:.0f} s wall)")
    best = result["best"][0]
    print(mae_line(*best["means"]["nnpd"]))  # the closest reading's NNPD, as runners end
    return 0


def cmd_bench_montecarlo(args: argparse.Namespace) -> int:
    """Monte Carlo speed against the plain solve_ivp way, and through-graph throughput."""
    from heli_sil.tools.bench import bench_montecarlo
    print(bench_montecarlo(args.runs, args.baseline_runs, args.graph_runs,
                           args.jobs or (os.cpu_count() or 1)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with all subcommands."""
    parser = argparse.ArgumentParser(prog="heli-sil", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    scen = sub.add_parser("scenario", help="inspect scenarios")
    scen_sub = scen.add_subparsers(dest="scenario_command", required=True, metavar="ACTION")
    show = scen_sub.add_parser("show", help="settings, reasons, hover voltages, LQR design")
    _add_scenario_arg(show)
    show.set_defaults(func=cmd_scenario_show)

    sim = sub.add_parser("simulate", help="run the closed loop in-process (no ROS)")
    sim.add_argument("--controller", required=True, choices=law_names())
    _add_scenario_arg(sim)
    sim.add_argument("--seed", type=_nonnegative_int, default=None,
                     help="seed of every random draw (default: the scenario's)")
    sim.add_argument("--duration", type=_positive_float, default=None, metavar="S",
                     help="simulated seconds (default: the scenario's)")
    sim.add_argument("--out", type=Path, default=None, metavar="FILE",
                     help="write the trajectory as CSV")
    sim.set_defaults(func=cmd_simulate)

    run = sub.add_parser("run", help="run the scenario through the ROS 2 graph, record a bag")
    run.add_argument("--controller", choices=list(CONTROLLERS), default=None)
    run.add_argument("--controller-cmd", default=None, metavar="COMMAND",
                     help="run this command as the controller instead of ours (any language; "
                          "contract: docs/controller_contract.md)")
    run.add_argument("--swap-at", type=_positive_float, default=None, metavar="S",
                     help="swap to --swap-to at this simulated time (lifecycle services)")
    run.add_argument("--swap-to", choices=list(CONTROLLERS), default=None)
    run.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None,
                     metavar="PORT", help="stream the topics live to Foxglove "
                     "(ws://127.0.0.1:PORT, default 8765)")
    run.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep",
                     help="lockstep: deterministic, as fast as the graph allows (default); "
                          "realtime: 100 Hz on the wall clock")
    run.add_argument("--duration", type=_positive_float, default=None, metavar="S")
    run.add_argument("--seed", type=_nonnegative_int, default=None)
    _add_scenario_arg(run)
    run.add_argument("--bag", type=Path, default=None, metavar="DIR",
                     help="bag directory to create (default: bags/<time>_<controller>_seed<N>)")
    run.add_argument("--domain-id", type=_domain_id, default=None, metavar="N",
                     help="ROS_DOMAIN_ID (default: a free one, 1-100)")
    run.add_argument("--param", type=_parameter, action="append", default=[],
                     metavar="NAME=VALUE", help="set a node parameter for this run, e.g. "
                     "nnpd.f_gain=10 or mass_step.interpretation=none (repeatable; YAML values)")
    run.set_defaults(func=cmd_run)

    ana = sub.add_parser("analyze", help="MAE of recorded bags, offline (no ROS graph)")
    ana.add_argument("bags", nargs="+", type=Path, metavar="BAG",
                     help="bag directories (rosbag2 layout) or .mcap files")
    ana.add_argument("--json", action="store_true", help="machine-readable output")
    ana.set_defaults(func=cmd_analyze)

    mc = sub.add_parser("montecarlo", help="the paper's Monte Carlo (resumable)")
    mc.add_argument("--runs", type=int, required=True, metavar="N", help="runs per controller")
    mc.add_argument("--controllers", default="pid,nnpd", help="comma-separated (default pid,nnpd)")
    mc.add_argument("--seed", type=_nonnegative_int, default=0,
                    help="seed S; run i uses the i-th seed spawned from S (default 0)")
    mc.add_argument("--through-graph", action="store_true",
                    help="every run through the lockstep ROS graph, recorded, MAE from the bags")
    mc.add_argument("--jobs", type=int, default=None, metavar="J",
                    help="parallel workers (graphs on separate domains); default: CPU count")
    mc.add_argument("--duration", type=_positive_float, default=None, metavar="S")
    mc.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="results directory (default results/montecarlo_<mode>_n<N>_seed<S>); "
                         "re-running with the same settings resumes")
    mc.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_scenario_arg(mc)
    mc.set_defaults(func=cmd_montecarlo)

    cal = sub.add_parser("calibrate", help="calibration study: the readings of the open "
                         "choices closest to the paper's Table 1 means (in-process Monte Carlo)")
    _add_scenario_arg(cal)
    cal.add_argument("--seed", type=_nonnegative_int, default=0)
    cal.add_argument("--shapes", type=int, default=48, metavar="N",
                     help="reference shapes screened under every discrete combination (48)")
    cal.add_argument("--screen-runs", type=int, default=4, metavar="N",
                     help="seeds per reading while screening and refining (4)")
    cal.add_argument("--refine-best", type=int, default=6, metavar="N",
                     help="readings refined (6)")
    cal.add_argument("--refine-shapes", type=int, default=24, metavar="N",
                     help="perturbed shapes around each refined reading (24)")
    cal.add_argument("--confirm-best", type=int, default=5, metavar="N",
                     help="best distinct readings confirmed (5)")
    cal.add_argument("--confirm-runs", type=int, default=100, metavar="N",
                     help="seeds per confirmed reading (100)")
    cal.add_argument("--duration", type=_positive_float, default=None, metavar="S")
    cal.add_argument("--jobs", type=int, default=None, metavar="J")
    cal.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="default results/calibration_seed<S>")
    cal.add_argument("--no-progress", action="store_true")
    cal.set_defaults(func=cmd_calibrate)

    from heli_sil.ros.introspect import add_parsers
    add_parsers(sub, _domain_id)

    par = sub.add_parser("params", help="the nodes' --params-file for a scenario")
    _add_scenario_arg(par)
    par.add_argument("--out", type=Path, default=None, metavar="FILE")
    par.set_defaults(func=cmd_params)

    bench = sub.add_parser("bench", help="benchmarks (measured as ratios in one run)")
    bench_sub = bench.add_subparsers(dest="bench_command", required=True, metavar="WHAT")
    lock = bench_sub.add_parser("lockstep", help="graph speed vs the plain DDS ping-pong rate")
    lock.add_argument("--duration", type=_positive_float, default=20.0, metavar="S",
                      help="simulated seconds of the graph run (default 20)")
    lock.add_argument("--round-trips", type=int, default=5000,
                      help="ping-pong round trips (default 5000)")
    lock.set_defaults(func=cmd_bench_lockstep)
    mcb = bench_sub.add_parser("montecarlo", help="in-process Monte Carlo vs a solve_ivp loop, "
                               "and through-graph runs per minute")
    mcb.add_argument("--runs", type=int, default=500, help="runs per controller (default 500)")
    mcb.add_argument("--baseline-runs", type=int, default=2,
                     help="solve_ivp runs per controller to time (default 2)")
    mcb.add_argument("--graph-runs", type=int, default=4,
                     help="graph runs per controller to time (default 4)")
    mcb.add_argument("--jobs", type=int, default=None, metavar="J")
    mcb.set_defaults(func=cmd_bench_montecarlo)

    paper = sub.add_parser("paper", help="the main job: the paper scenario for both "
                           "controllers through the graph (one bag each)")
    _add_scenario_arg(paper)
    paper.add_argument("--seed", type=_nonnegative_int, default=None)
    paper.add_argument("--in-process", action="store_true",
                       help="run the closed loops in-process instead (no ROS)")
    paper.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="one directory for bags, Monte Carlo and report (default: bags "
                            "in bags/<time>_paper_seed<N>, the rest in results/<same>)")
    paper.add_argument("--runs", type=int, default=500, metavar="N",
                       help="Monte Carlo runs per controller for Table 1 (default 500)")
    paper.add_argument("--no-sensitivity", action="store_true")
    paper.add_argument("--sensitivity-runs", type=int, default=20, metavar="N")
    paper.add_argument("--no-progress", action="store_true")

    rep = sub.add_parser("report", help="Table 1, figures 4-7, assumptions (and sensitivity)")
    _add_scenario_arg(rep)
    rep.add_argument("--runs", type=int, default=500, metavar="N",
                     help="Monte Carlo runs per controller (default 500)")
    rep.add_argument("--seed", type=_nonnegative_int, default=0)
    rep.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="default results/report_n<N>_seed<S>")
    rep.add_argument("--bags", type=Path, nargs=2, metavar=("PID_BAG", "NNPD_BAG"),
                     help="draw the figures from these bags (default: in-process runs)")
    rep.add_argument("--sensitivity", action="store_true",
                     help="add the table of how the MAE moves with each open choice")
    rep.add_argument("--sensitivity-runs", type=int, default=20, metavar="N",
                     help="runs per controller and point (default 20)")
    rep.add_argument("--jobs", type=int, default=None, metavar="J")
    rep.add_argument("--duration", type=_positive_float, default=None, metavar="S",
                     help="simulated seconds per run (default: the scenario's)")
    rep.add_argument("--no-progress", action="store_true")
    rep.set_defaults(func=cmd_report)
    paper.set_defaults(func=cmd_paper)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``heli-sil``."""
    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ConfigError as err:
        print(f"heli-sil: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("heli-sil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
