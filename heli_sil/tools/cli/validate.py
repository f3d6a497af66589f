"""``heli-sil validate``: Table 1 predicted on a parameter set against Table 1 measured on a rig.

Measured: per controller, one graph run per seed of ``run_seeds(S, N)`` (the Monte Carlo's)
with the rig's driver in the plant's place (``run --plant-cmd``), the controllers designed on
the parameter set, each recorded to ``DIR/measured/<controller>_<i>`` (its node log beside
it), MAE from the bags. Predicted: the same seeds in-process on the parameter set
(``simulate_batch``). The comparison is heli_sil.evaluation.validation's; ``--from-bags DIR``
redoes it from the bags a validation recorded, without a graph.
"""

from __future__ import annotations

import argparse
import re
import shlex
import shutil
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from heli_core.config import ConfigError
from heli_sil.contract.graph import CONTROLLERS
from heli_sil.evaluation.validation import (
    RunMae,
    ValidationSettings,
    format_table,
    validate,
)
from heli_sil.tools.cli.common import load, nonnegative_int, parameter, positive_float

if TYPE_CHECKING:  # the model is imported where it is used (cli.common)
    from heli_core.scenario import LoadedScenario
    from heli_sil.contract.run_params import RunRequest

MEASURED = "measured"  # DIR/measured/<controller>_<i>: the rig's bags
BAG_NAME = re.compile(r"(?P<controller>[a-z]+)_(?P<run>\d+)")
FILE_SUFFIXES = (".py", ".yaml", ".yml")  # arguments of --plant-cmd that name files


@dataclass(frozen=True)
class MeasuredRun:
    """One graph run to do on the rig: its controller, index, seed and bag."""

    controller: str
    run: int
    seed: int
    bag: Path

    @property
    def log(self) -> Path:
        """The run's node log, beside its bag."""
        return self.bag.with_name(self.bag.name + ".log")


def positive_int(text: str) -> int:
    """An integer >= 1 (argparse type)."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def plant_argv(text: str) -> list[str]:
    """--plant-cmd as argv, refused unless its executable (and the files it names) exist."""
    argv = shlex.split(text)
    if not argv:
        raise ConfigError("--plant-cmd is empty")
    if shutil.which(argv[0]) is None:
        raise ConfigError(f"--plant-cmd: no executable {argv[0]!r} (neither a file that may "
                          "be executed nor a command on PATH)")
    for arg in argv[1:]:
        if not arg.startswith("-") and arg.endswith(FILE_SUFFIXES) and not Path(arg).is_file():
            raise ConfigError(f"--plant-cmd: no file {arg}")
    return argv


def controllers_of(text: str) -> tuple[str, ...]:
    """--controllers as names of our controllers."""
    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    unknown = [n for n in names if n not in CONTROLLERS]
    if not names or unknown:
        raise ConfigError(f"--controllers: unknown {unknown or text!r}; ours: "
                          f"{', '.join(CONTROLLERS)}")
    return names


def _request(loaded: LoadedScenario, run: MeasuredRun, duration_s: float | None,
             plant_cmd: list[str]) -> RunRequest:
    """``heli-sil run --controller C --seed S --parameter-set SET --plant-cmd CMD``'s request."""
    from heli_sil.contract.run_params import RunRequest, run_info  # defers Numba and SciPy
    info = run_info(loaded, run.seed, controller=run.controller, mode="lockstep",
                    controller_cmd=None, plant_cmd=shlex.join(plant_cmd),
                    duration_s=duration_s or loaded.scenario.duration_s)
    return RunRequest(controller=run.controller, mode="lockstep", seed=run.seed,
                      scenario_file=loaded.path.resolve(), bag_dir=run.bag.resolve(),
                      duration_s=duration_s, domain_id=None, run_info=info,
                      overrides={"parameter_set": loaded.scenario.parameter_set},
                      plant_cmd=plant_cmd)


def measured_mae(controller: str, run: int, seed: int | None, bag: Path,
                 failure: str | None = None) -> tuple[RunMae, dict[str, Any]]:
    """A measured run's MAE from its bag (a failure when the run or its bag was not whole).

    ``seed`` None: the bag's (its run info); the run info comes back with the MAE.
    """
    from heli_sil.evaluation.analysis import analyze_bag  # defers mcap
    report = analyze_bag(bag)
    if seed is None:
        if report.run_info is None or "seed" not in report.run_info:
            raise ConfigError(f"--from-bags: {bag} holds no run info with its seed "
                              f"({report.error or 'not a heli-sil bag'})")
        seed = int(report.run_info["seed"])
    problems = [failure] if failure else []
    if report.error is not None:
        problems.append(report.error)
    problems += [w for w in report.warnings if w.startswith(("ends early", "gap", "cut off"))]
    if problems or report.mae_theta_deg is None or report.mae_psi_deg is None:
        return RunMae(controller, run, seed, None, None, "; ".join(problems) or "no MAE",
                      str(bag)), report.run_info or {}
    return RunMae(controller, run, seed, report.mae_theta_deg, report.mae_psi_deg, None,
                  str(bag)), report.run_info or {}


def _measure_one(loaded: LoadedScenario, run: MeasuredRun, duration_s: float | None,
                 plant_cmd: list[str], stop: threading.Event) -> tuple[RunMae, float]:
    """One graph run on the rig; its MAE and wall time."""
    from heli_sil.tools.orchestrator import run_graph_result  # defers Numba and SciPy
    start = time.perf_counter()
    with run.log.open("w", encoding="utf-8") as out:
        outcome = run_graph_result(_request(loaded, run, duration_s, plant_cmd), out, stop)
    failure = None
    if outcome.code != 0:
        failure = f"the graph run ended with exit {outcome.code} (log {run.log})"
    elif outcome.summary is not None and (problems := outcome.summary.problems()):
        failure = f"the rig's driver says: {problems}"
    mae, _ = measured_mae(run.controller, run.run, run.seed, run.bag, failure)
    return mae, time.perf_counter() - start


def measure(loaded: LoadedScenario, runs: list[MeasuredRun], duration_s: float | None,
            plant_cmd: list[str], jobs: int) -> list[RunMae]:
    """Every run on the rig, ``jobs`` graphs at a time; Ctrl-C stops them cleanly."""
    stop = threading.Event()
    done: dict[int, RunMae] = {}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        pending: dict[Future[tuple[RunMae, float]], int] = {
            pool.submit(_measure_one, loaded, r, duration_s, plant_cmd, stop): k
            for k, r in enumerate(runs)}
        try:
            while pending:
                finished, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                for future in finished:
                    k = pending.pop(future)
                    mae, wall = future.result()
                    done[k] = mae
                    result = (f"theta {mae.mae_theta_deg:.4f} psi {mae.mae_psi_deg:.4f} deg"
                              if mae.failure is None else f"FAILED: {mae.failure}")
                    print(f"measured {mae.controller} run {mae.run} (seed {mae.seed}): "
                          f"{result}; {wall:.1f} s wall, bag {runs[k].bag}", flush=True)
        except KeyboardInterrupt:
            stop.set()  # each graph stops in order and finishes its bag
            raise
    return [done[k] for k in range(len(runs))]


def predict(loaded: LoadedScenario, measured: list[RunMae], duration_s: float | None
            ) -> list[RunMae]:
    """The measured runs' seeds in-process on the parameter set (one batch per controller)."""
    from heli_core.simulate import simulate_batch  # defers Numba and SciPy
    out: list[RunMae] = []
    for controller in dict.fromkeys(r.controller for r in measured):
        runs = [r for r in measured if r.controller == controller]
        mae = simulate_batch(loaded, controller, [r.seed for r in runs], duration_s)
        out += [RunMae(controller, r.run, r.seed, float(m[0]), float(m[1]))
                for r, m in zip(runs, mae, strict=True)]
    return out


def _ran(info: dict[str, Any], bag: Path) -> tuple[str, str, float]:
    """(scenario file, parameter set, duration) a bag's run info says its run had."""
    try:
        return (str(info["scenario_file"]), str(info["scenario"]["parameter_set"]),
                float(info["duration_s"]))
    except (KeyError, TypeError, ValueError) as err:
        raise ConfigError(f"--from-bags: {bag}: its run info lacks the scenario, parameter set "
                          f"or duration ({err})") from err


def _from_bags(args: argparse.Namespace) -> tuple[LoadedScenario, list[RunMae], float | None]:
    """The measured runs of an earlier validation's bags, and the scenario they ran."""
    folder = args.from_bags / MEASURED
    order = list(CONTROLLERS)  # pid, nnpd: as a measured validation runs them

    def key(p: Path) -> tuple[int, str, int]:
        controller, run = p.name.rsplit("_", 1)
        return (order.index(controller) if controller in order else len(order), controller,
                int(run))
    bags = sorted((p for p in folder.glob("*_*") if p.is_dir() and BAG_NAME.fullmatch(p.name)),
                  key=key)
    if not bags:
        raise ConfigError(f"--from-bags: no bags <controller>_<i> under {folder}")
    measured: list[RunMae] = []
    used: set[tuple[str, str, float]] = set()
    for bag in bags:
        m = BAG_NAME.fullmatch(bag.name)
        assert m is not None  # filtered above
        if args.controllers is None or m["controller"] in args.controllers:
            mae, info = measured_mae(m["controller"], int(m["run"]), None, bag)
            measured.append(mae)
            used.add(_ran(info, bag))
    if not measured:
        raise ConfigError(f"--from-bags: no bags of {', '.join(args.controllers)} under "
                          f"{folder}")
    if len(used) > 1:
        raise ConfigError(f"--from-bags: the bags ran different settings (scenario, parameter "
                          f"set, duration): {sorted(used)}")
    scenario_file, parameter_set, duration_s = used.pop()
    args.scenario = args.scenario or Path(scenario_file)
    if args.parameter_set is None:
        args.parameter_set = Path(parameter_set)
    loaded = load(args)
    if loaded.path.resolve() != Path(scenario_file).resolve():
        raise ConfigError(f"--from-bags: the bags ran the scenario {scenario_file}, not "
                          f"{loaded.path}")
    if loaded.scenario.parameter_set != parameter_set:
        raise ConfigError(f"--from-bags: the bags' controllers were designed on "
                          f"{parameter_set}, not on {loaded.scenario.parameter_set}")
    return loaded, measured, duration_s


def cmd_validate(args: argparse.Namespace) -> int:
    """Measure (or read) the rig's Table 1, predict it on the set, compare; 0 if all within."""
    if (args.plant_cmd is None) == (args.from_bags is None):
        raise ConfigError("give one of --plant-cmd (measure on the rig) and --from-bags DIR "
                          "(compare the bags of an earlier validation)")
    args.controllers = None if args.controllers is None else controllers_of(args.controllers)
    start = time.perf_counter()
    if args.from_bags is not None:
        loaded, measured, duration_s = _from_bags(args)
        out, plant_cmd, seed = args.out or args.from_bags, None, None
    else:
        if args.parameter_set is None:
            raise ConfigError("--parameter-set is needed: the set to predict on, and the "
                              "controllers' design")
        from heli_core.seeding import run_seeds  # defers NumPy (cli.common)
        argv = plant_argv(args.plant_cmd)
        # the set loads and the scenario holds on it, before any graph; with --param, the
        # graph's scenario file is a copy with it in (cli.common.derived_scenario_file)
        loaded = load(args, graph=True)
        out = args.out or Path("results") / f"{time.strftime('%Y%m%d-%H%M%S')}_validate"
        seeds = run_seeds(args.seed, args.runs)
        runs = [MeasuredRun(c, i, s, out / MEASURED / f"{c}_{i}")
                for c in (args.controllers or tuple(CONTROLLERS)) for i, s in enumerate(seeds)]
        if taken := [str(r.bag) for r in runs if r.bag.exists()]:
            raise ConfigError(f"bag directory {taken[0]} exists already, not overwriting "
                              f"(--from-bags {out} compares the bags there)")
        (out / MEASURED).mkdir(parents=True, exist_ok=True)
        print(f"validate: {len(runs)} graph run{'s' * (len(runs) != 1)} on the rig "
              f"({shlex.join(argv)}), "
              f"{args.jobs} at a time; node logs beside the bags under {out / MEASURED}",
              flush=True)
        duration_s, plant_cmd, seed = args.duration, shlex.join(argv), args.seed
        measured = measure(loaded, runs, duration_s, argv, args.jobs)
    settings = ValidationSettings(parameter_set=loaded.scenario.parameter_set,
                                  scenario=str(loaded.path), plant_cmd=plant_cmd, seed=seed,
                                  duration_s=duration_s, tolerance=args.tolerance)
    result = validate(settings, measured, predict(loaded, measured, duration_s))
    print(format_table(result))
    out.mkdir(parents=True, exist_ok=True)
    (out / "validation.json").write_text(result.to_json() + "\n", encoding="utf-8")
    print(f"wrote {out / 'validation.json'}")
    print(f"validate took {time.perf_counter() - start:.1f} s wall", file=sys.stderr)
    return 0 if result.all_within else 1


def add_parsers(sub: Any) -> None:
    """Register validate."""
    p = sub.add_parser(
        "validate", help="Table 1 predicted on a parameter set against Table 1 measured on a "
        "rig (its driver in the plant's place)",
        description="Measure each controller's Table 1 row on a rig (one graph run per seed, "
        "the rig's driver in the plant's place, the controllers designed on the parameter "
        "set), predict it in-process on the parameter set with the same seeds, and print "
        "both means, the relative error (predicted - measured) / measured and whether it lies "
        "within the tolerance; write DIR/validation.json. Exit 0 when every figure is within "
        "the tolerance, 1 when one is not (or a run failed on the rig), 2 on a bad input "
        "(checked before any graph starts).")
    p.add_argument("--plant-cmd", default=None, metavar="COMMAND",
                   help="the rig's driver, run in the plant's place (as `run --plant-cmd`); "
                        "its executable and the .py/.yaml files it names must exist")
    p.add_argument("--from-bags", type=Path, default=None, metavar="DIR",
                   help="no graph: compare the bags an earlier validation recorded under "
                        "DIR/measured (their seeds, scenario and parameter set)")
    p.add_argument("--parameter-set", type=Path, default=None, metavar="SET",
                   help="the parameter set to predict on and design the controllers on (a "
                        "file, e.g. `identify --out`'s, or a shipped name)")
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario YAML file or shipped name (default: paper)")
    p.add_argument("--param", type=parameter, action="append", default=[],
                   metavar="NAME=VALUE", help="a scenario setting for both the rig's runs and "
                   "the prediction, e.g. the remedy a refusal names (repeatable; YAML values)")
    p.add_argument("--runs", type=positive_int, default=5, metavar="N",
                   help="runs per controller (default 5)")
    p.add_argument("--controllers", default=None, metavar="LIST",
                   help=f"comma-separated (default: {','.join(CONTROLLERS)}; with --from-bags, "
                        "those found)")
    p.add_argument("--seed", type=nonnegative_int, default=0, metavar="S",
                   help="run i uses the i-th seed spawned from S, as the Monte Carlo's "
                        "(default 0)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="simulated seconds per run (default: the scenario's)")
    p.add_argument("--tolerance", type=positive_float, default=0.10, metavar="FRACTION",
                   help="largest |relative error| of a figure within tolerance (default 0.10)")
    p.add_argument("--jobs", type=positive_int, default=1, metavar="J",
                   help="graphs at a time (default 1; 2 on 2 free cores)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="where the bags and validation.json go (default: "
                        "results/<time>_validate; with --from-bags, its DIR)")
    p.set_defaults(func=cmd_validate)
