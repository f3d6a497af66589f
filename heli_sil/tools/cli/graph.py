"""Graph subcommands: ``run`` and ``controller``.

``run``: the scenario through the ROS 2 graph, recorded. ``controller``: one of our
controllers on its own, for a plant on another host.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from heli_core.config import ConfigError
from heli_sil.contract.graph import CONTROLLERS
from heli_sil.contract.parameter_types import typed
from heli_sil.contract.plant_settings import SETTINGS
from heli_sil.tools.cli.common import (
    add_scenario_arg,
    domain_id,
    given_params,
    load,
    mae_line,
    nonnegative_int,
    parameter,
    parameter_set_override,
    positive_float,
    scenario_params,
)


def default_bag_dir(controller: str, seed: int) -> Path:
    """bags/<date-time>_<controller>_seed<N> (relative to the working directory)."""
    return Path("bags") / f"{time.strftime('%Y%m%d-%H%M%S')}_{controller}_seed{seed}"


def node_parameter(name: str) -> bool:
    """Whether a --param name not a scenario setting is a node's: undotted, a plant's, swap.*.

    Dotted names are scenario settings (or a controller's swap.*); a typo in one would
    otherwise be declared by no node and silently change nothing.
    """
    return "." not in name or name in SETTINGS or name.startswith("swap.")


def checked_overrides(args: argparse.Namespace, loaded: Any) -> dict[str, object]:
    """The --param values (a dotted name no node declares refused) and --parameter-set's.

    Each in the type the nodes declare and inside their range (an integer for a double
    converted), and the controllers' design made as their nodes make it: a value a node
    would refuse is refused here, before any process starts (issue 38). The scenario
    settings were applied and checked by ``load(args, node_parameter, ...)``.
    """
    from heli_core.design import checked_design  # defers Numba and SciPy

    scenario = scenario_params(args, loaded, node_parameter)  # refuses an unknown name
    node = {k: typed(k, v, SETTINGS[k][0]) if k in SETTINGS else v
            for k, v in dict(args.param).items() if k not in scenario}
    try:
        checked_design(loaded)
    except ConfigError as err:
        raise ConfigError(f"{given_params(scenario)}: {err}" if scenario else str(err)) from err
    return {**parameter_set_override(args), **node, **scenario}


def _run_options(args: argparse.Namespace) -> tuple[list[str] | None, str | None,
                                                    list[str] | None]:
    """(the external controller's argv, the other controller, the plant's argv), checked.

    Options that cannot go together are refused here, before any process starts.
    """
    if (args.controller is None) == (args.controller_cmd is None):
        raise ConfigError("give exactly one of --controller and --controller-cmd")
    external = shlex.split(args.controller_cmd) if args.controller_cmd is not None else None
    if external is not None and not external:
        raise ConfigError("--controller-cmd is empty")
    if (args.swap_at is None) != (args.swap_to is None):
        raise ConfigError("--swap-at and --swap-to go together (--standby starts the other "
                          "controller for a swap by hand)")
    if args.standby is not None and args.swap_to is not None:
        raise ConfigError("--standby and --swap-to both start the other controller: give one")
    other, option = ((args.swap_to, "--swap-to") if args.standby is None
                     else (args.standby, "--standby"))
    if other is not None and other == args.controller:
        raise ConfigError(f"{option} {other} is the controller already running")
    if other is not None and external is not None:
        raise ConfigError(f"{option} needs one of our controllers (--controller)")
    for flag in ("netns", "remote_controller"):
        option = "--" + flag.replace("_", "-")
        if getattr(args, flag) and (external is not None or other is not None):
            raise ConfigError(f"{option} runs one of our controllers on the other host "
                              "(--controller), without --swap-to or --standby")
    if args.netns and args.remote_controller:
        raise ConfigError("--netns starts both hosts' commands itself: no --remote-controller")
    if args.netns and args.foxglove is not None:
        raise ConfigError("--foxglove with --netns: the bridge would listen inside the plant's "
                          "namespace, out of this machine's reach")
    if args.remote_controller and args.domain_id is None:
        raise ConfigError("--remote-controller needs --domain-id: the controller's host "
                          "uses the same one")
    plant_cmd = shlex.split(args.plant_cmd) if getattr(args, "plant_cmd", None) else None
    if plant_cmd is not None and (args.netns or args.remote_controller):
        raise ConfigError("--plant-cmd runs the driver here, with the rest of the graph")
    return external, other, plant_cmd


def cmd_run(args: argparse.Namespace) -> int:
    """Run the scenario through the ROS 2 graph and print the MAE computed from the bag."""
    # defers Numba and SciPy
    from heli_sil.tools.orchestrator import RunRequest, run_graph_result, run_info

    # reject a bad scenario before starting any process
    loaded = load(args, node_parameter, graph=True)
    seed = loaded.scenario.seed if args.seed is None else args.seed
    external, other, plant_cmd = _run_options(args)
    controller = args.controller or "external"
    bag = args.bag if args.bag is not None else default_bag_dir(controller, seed)
    if bag.exists():
        raise ConfigError(f"bag directory {bag} exists already, not overwriting")
    overrides = checked_overrides(args, loaded)
    req = RunRequest(controller=controller, mode=args.mode, seed=seed, overrides=overrides,
                     scenario_file=loaded.path.resolve(), bag_dir=bag.resolve(),
                     duration_s=args.duration, domain_id=args.domain_id,
                     run_info=run_info(loaded, seed, controller=controller, mode=args.mode,
                                       controller_cmd=args.controller_cmd,
                                       duration_s=args.duration or loaded.scenario.duration_s),
                     controller_cmd=external, swap_to=other, swap_at_s=args.swap_at,
                     foxglove_port=args.foxglove, remote_controller=args.remote_controller,
                     plant_cmd=plant_cmd)
    if args.netns:
        from heli_sil.tools.hosts import run_in_namespaces  # defers Numba and SciPy
        return report_bag(bag, run_in_namespaces(req))
    outcome = run_graph_result(req)
    if outcome.refused is not None:  # before the first state: no bag worth reading
        node, said, code = outcome.refused.node, outcome.refused.said, outcome.refused.exit_code
        said = said.removeprefix("error: ")
        print(f"heli-sil: error: {node} refused to start (exit {code}): {said}",
              file=sys.stderr)
        return 2 if code == 2 else 1  # 2: a configuration it refused, as the CLI's own
    return report_bag(bag, outcome.code)


def report_bag(bag: Path, code: int) -> int:
    """After a run: the bag's sample count and the MAE line (last); the run's exit code."""
    # defers mcap
    from heli_sil.contract.rosbag import BagError
    from heli_sil.evaluation.analysis import read_trajectory

    if not (bag / "metadata.yaml").exists():
        print(f"heli-sil: the bag at {bag} was not finished"
              + (f"; what it holds: heli-sil analyze {bag}" if bag.exists() else ""),
              file=sys.stderr)
        return code or 1
    try:
        traj = read_trajectory(bag)
    except BagError as err:
        print(f"heli-sil: error: {err}", file=sys.stderr)
        return code or 1
    print(f"bag {bag}: {len(traj.stamp_ns)} samples")
    print(mae_line(*traj.mae_deg()))
    return code


def cmd_controller(args: argparse.Namespace) -> int:
    """One of our controllers on its own, for a plant on another host (heli_sil.tools.hosts)."""
    # defers Numba and SciPy
    from heli_sil.tools.hosts import run_controller_alone
    from heli_sil.tools.orchestrator import RunRequest

    loaded = load(args, node_parameter, graph=True)
    seed = loaded.scenario.seed if args.seed is None else args.seed
    req = RunRequest(controller=args.kind, mode=args.mode, seed=seed,
                     overrides=checked_overrides(args, loaded),
                     scenario_file=loaded.path.resolve(), bag_dir=Path.cwd(),
                     duration_s=args.duration, domain_id=args.domain_id, run_info="")
    return run_controller_alone(req)


def add_run_settings(p: argparse.ArgumentParser) -> None:
    """What a run and its controller on another host must agree on."""
    p.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep",
                   help="lockstep: deterministic, as fast as the graph allows (default); "
                        "realtime: 100 Hz on the wall clock")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S")
    p.add_argument("--seed", type=nonnegative_int, default=None)
    add_scenario_arg(p)
    p.add_argument("--param", type=parameter, action="append", default=[],
                   metavar="NAME=VALUE", help="set a node parameter for this run, e.g. "
                   "nnpd.f_gain=10 or mass_step.interpretation=none (repeatable; YAML values)")


def add_plant_cmd_arg(p: argparse.ArgumentParser) -> None:
    """--plant-cmd: a rig's driver node in the plant's place."""
    p.add_argument("--plant-cmd", default=None, metavar="COMMAND",
                   help="run this command in the plant's place: a rig's driver (or another "
                        "simulator) that publishes /clock, /joint_states and /diagnostics as "
                        "heli_plant, answers in lockstep and exits after its last sample (or "
                        "publishes a RunSummary on /heli_plant/run_summary, as the plant does)")


def add_parsers(sub: Any) -> None:
    """Register run."""
    run = sub.add_parser("run", help="run the scenario through the ROS 2 graph, record a bag")
    run.add_argument("--controller", choices=list(CONTROLLERS), default=None)
    run.add_argument("--controller-cmd", default=None, metavar="COMMAND",
                     help="run this command as the controller instead of ours (any language; "
                          "contract: docs/controller_contract.md)")
    run.add_argument("--swap-at", type=positive_float, default=None, metavar="S",
                     help="swap to --swap-to at this simulated time (lifecycle services)")
    run.add_argument("--swap-to", choices=list(CONTROLLERS), default=None)
    run.add_argument("--standby", choices=list(CONTROLLERS), default=None,
                     help="also start this controller, inactive, for a swap by hand "
                          "(`heli-sil swap`, `ros2 lifecycle set`)")
    run.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None,
                     metavar="PORT", help="stream the topics live to Foxglove "
                     "(ws://127.0.0.1:PORT, default 8765)")
    add_run_settings(run)
    add_plant_cmd_arg(run)
    run.add_argument("--bag", type=Path, default=None, metavar="DIR",
                     help="bag directory to create (default: bags/<time>_<controller>_seed<N>)")
    run.add_argument("--domain-id", type=domain_id, default=None, metavar="N",
                     help="ROS_DOMAIN_ID (default: a free one, 1-100)")
    run.add_argument("--remote-controller", action="store_true",
                     help="the controller runs on another host (`heli-sil controller` there): "
                          "start the rest here and wait for it over the network; needs "
                          "--domain-id (README, 'The controller on a second machine')")
    run.add_argument("--netns", action="store_true",
                     help="(root) the plant, reference and recorder in one network namespace, "
                          "the controller in another, DDS over UDP across a veth pair")
    run.set_defaults(func=cmd_run)
    ctl = sub.add_parser("controller", help="run one of our controllers on its own, for a "
                         "plant on another host (`run --remote-controller` there)")
    ctl.add_argument("kind", choices=list(CONTROLLERS))
    ctl.add_argument("--domain-id", type=domain_id, required=True, metavar="N",
                     help="ROS_DOMAIN_ID: the plant host's")
    add_run_settings(ctl)
    ctl.set_defaults(func=cmd_controller)

