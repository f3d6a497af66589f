"""What every subcommand group shares: argument types, the scenario argument, the mae line."""

from __future__ import annotations

import argparse
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from heli_core.config import ConfigError, flatten
from heli_sil.contract.parameter_types import typed

if TYPE_CHECKING:  # the model (Numba, SciPy) is imported by the commands that use it only:
    # `heli-sil topic`, `node`, `param`, `diagnostics` and `swap` start in half the time
    from heli_core.scenario import LoadedScenario


def mae_line(theta_deg: float, psi_deg: float) -> str:
    """The runners' closing line."""
    return f"mae_theta_deg={theta_deg:.6f} mae_psi_deg={psi_deg:.6f}"


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (argparse type)."""
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (argparse type)."""
    value = float(text)
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def domain_id(text: str) -> int:
    """A ROS domain id, 0..232 (argparse type)."""
    value = int(text)
    if not 0 <= value <= 232:
        raise argparse.ArgumentTypeError(f"a ROS domain id is 0..232, got {value}")
    return value


def parameter(text: str) -> tuple[str, object]:
    """NAME=VALUE with a YAML value (argparse type)."""
    name, sep, value = text.partition("=")
    if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.]*", name):
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name, yaml.safe_load(value)
    except yaml.YAMLError as err:
        raise argparse.ArgumentTypeError(f"{name}: value is not YAML: {err}") from err


def add_scenario_arg(p: argparse.ArgumentParser) -> None:
    """The --scenario option every scenario command has."""
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario YAML file (default: the paper's, "
                   "heli_core/data/scenarios/paper.yaml)")
    p.add_argument("--parameter-set", type=Path, default=None, metavar="FILE",
                   help="the rig's parameter set instead of the scenario's (a file, e.g. "
                   "written by `heli-sil identify`, or a shipped name); its friction too")


def add_param_arg(p: argparse.ArgumentParser) -> None:
    """--param NAME=VALUE of a command that takes scenario settings only."""
    p.add_argument("--param", type=parameter, action="append", default=[],
                   metavar="NAME=VALUE", help="set a scenario setting, e.g. "
                   "disturbance.value=0.004 or hover_margin_fraction=0.1 (repeatable; YAML "
                   "values; `heli-sil scenario show` lists them); a refused scenario names "
                   "the one that would apply its remedy")


def scenario_params(args: argparse.Namespace, loaded: LoadedScenario,
                    other: Callable[[str], bool] | None = None) -> dict[str, object]:
    """The scenario settings among --param, each in its declared type and range.

    A name neither a setting nor ``other``'s is refused; so is a value of the wrong type or
    outside the range the nodes declare (heli_sil.contract.parameter_types: an integer for
    a double is converted, as a node would need it).
    """
    given = dict(getattr(args, "param", None) or [])
    defaults = flatten(loaded.scenario)
    unknown = sorted(k for k in given if k not in defaults and not (other and other(k)))
    if unknown:
        raise ConfigError(f"unknown scenario setting(s) in --param: {', '.join(unknown)} "
                          "(`heli-sil scenario show` lists them)")
    return {k: typed(k, v, defaults[k]) for k, v in given.items() if k in defaults}


def load(args: argparse.Namespace, other: Callable[[str], bool] | None = None,
         check: bool = True, graph: bool = False) -> LoadedScenario:
    """The scenario the arguments name (the paper's by default), checked if ``check``.

    On --parameter-set when given, with the scenario settings among --param applied before
    the check: a --param can apply the remedy a refusal names. ``other``: the --param names
    that are not scenario settings the command takes (node parameters); any other is refused.
    ``graph``: the run goes through the graph, whose nodes check the scenario file with the
    settings each declares only (heli_sil.ros.scenario_parameters): with a --param, the
    graph's file is a copy with it written in (``derived_scenario_file``; args.scenario).
    """
    # defers Numba and SciPy
    from heli_core.scenario import load_scenario, with_overrides, with_parameter_set
    loaded = load_scenario(args.scenario, check=False)
    if getattr(args, "parameter_set", None) is not None:
        loaded = with_parameter_set(loaded, args.parameter_set, check=False)
    values = scenario_params(args, loaded, other)
    if values and graph:
        # each node checks the scenario file with only the settings it declares
        # (heli_sil.ros.scenario_parameters): the graph gets a file with the --param in it
        args.scenario = derived_scenario_file(loaded.path, values)
        loaded = load_scenario(args.scenario, check=False)
        if getattr(args, "parameter_set", None) is not None:
            loaded = with_parameter_set(loaded, args.parameter_set, check=False)
    if values:
        try:
            return with_overrides(loaded, values, check=check)
        except ConfigError as err:
            raise ConfigError(f"{given_params(values)}: {err}") from err
    if check:
        loaded.check_feasible()
    return loaded


def given_params(values: dict[str, object]) -> str:
    """``--param a=1, b=2``: what a refusal of the values the user typed names first."""
    return "--param " + ", ".join(f"{k}={v!r}" for k, v in values.items())


DERIVED_SCENARIOS = "heli-sil-scenarios"  # under the temporary directory: --param's files


def derived_scenario_file(base: Path, values: dict[str, object]) -> Path:
    """A copy of the scenario file ``base`` with ``values`` (dotted settings) written in.

    Each changed setting's reason says it came from --param; the file is named by its
    content (the same --param, the same file) and lies in the temporary directory, and the
    scenario it holds goes into every bag's run info as well.
    """
    import hashlib
    import tempfile

    data = yaml.safe_load(base.read_text(encoding="utf-8"))
    for dotted, value in values.items():
        node = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node.setdefault(key, {})
        old = node.get(leaf)
        was = old.get("value") if isinstance(old, dict) else old
        node[leaf] = {"value": value, "reason": f"--param {dotted}={value!r} (the scenario "
                                               f"file {base} has {was!r})"}
    ps = data.get("parameter_set")
    ps_value = ps.get("value") if isinstance(ps, dict) else ps
    if isinstance(ps_value, str) and ps_value.endswith(".yaml") and \
            not Path(ps_value).is_absolute():  # a set beside the scenario stays found
        resolved = str((base.parent / ps_value).resolve())
        data["parameter_set"] = ({**ps, "value": resolved} if isinstance(ps, dict)
                                 else resolved)
    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    folder = Path(tempfile.gettempdir()) / DERIVED_SCENARIOS
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{base.stem}-{digest}.yaml"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)  # atomic: two runs of one --param share the file
    return path


def parameter_set_override(args: argparse.Namespace) -> dict[str, object]:
    """The node parameter that puts a graph's nodes on --parameter-set ({} without one)."""
    given = getattr(args, "parameter_set", None)
    if given is None:
        return {}
    return {"parameter_set": str(given.resolve()) if given.suffix == ".yaml" else str(given)}
