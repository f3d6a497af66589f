"""Scenario settings as ROS 2 parameters, validated by the core's own loader.

Each node declares the scenario leaves it uses as dotted parameters (``mass_step.time_s``,
``nnpd.f_gain``, ...), with the scenario file's values as defaults, so ``--params-file`` and
``ros2 param set`` override them. A candidate set of values is turned back into a Scenario by
``heli_core.scenario.with_overrides`` and checked for feasibility and a valid design: one
validation for files, start-up and live sets, whose message the caller sees as the reason.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from heli_core.config import ConfigError, flatten
from heli_core.scenario import LoadedScenario, load_scenario, with_overrides
from heli_sil.contract.parameter_types import FLOAT_RANGES, INT_RANGES, ros_type, typed

UNITS = (("_deg", "deg"), ("_rad_s", "rad/s"), ("_s", "s"), ("_volts", "V"),
         ("_n_m_s_per_rad", "N m s/rad"), ("_n_m", "N m"), ("_kg", "kg"))

def _descriptor(name: str, value: Any, reasons: dict[str, str], read_only: bool
                ) -> ParameterDescriptor:
    unit = next((u for suffix, u in UNITS if name.endswith(suffix)), "")
    text = reasons.get(name, "scenario setting")
    d = ParameterDescriptor(description=f"{text}" + (f" [unit: {unit}]" if unit else ""),
                            read_only=read_only)
    if name in FLOAT_RANGES:
        lo, hi = FLOAT_RANGES[name]
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if name in INT_RANGES:
        lo_i, hi_i = INT_RANGES[name]
        d.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=1)]
    return d


class ScenarioParameters:
    """Declares scenario leaves on a node and keeps the validated scenario in ``loaded``.

    ``prefixes`` select the leaves (a leaf is declared when its name starts with one of them).
    ``on_change`` is called with the new LoadedScenario after an accepted live set; leaves
    starting with one of ``read_only`` cannot be changed at run time.
    """

    def __init__(self, node: Node, prefixes: Iterable[str],
                 on_change: Callable[[LoadedScenario], None] | None = None,
                 read_only: Iterable[str] = (), validate: Callable[[LoadedScenario], None]
                 | None = None) -> None:
        self._node = node
        self._base: tuple[tuple[str, int], LoadedScenario] | None = None  # for_run's file
        self._on_change = on_change
        self._validate = validate
        path = node.declare_parameter(
            "scenario_file", "", ParameterDescriptor(
                description="scenario YAML (empty: the paper's); other parameters override it",
                read_only=True)).value
        base = load_scenario(Path(path) if path else None, check=False)
        defaults = flatten(base.scenario)
        self.names = [n for n in defaults if any(n.startswith(p) for p in prefixes)]
        frozen = tuple(read_only)  # prefixes, like ``prefixes``
        for name in self.names:
            _typed_override(node, name, defaults[name])
            node.declare_parameter(name, defaults[name], _descriptor(
                name, defaults[name], base.reasons, any(name.startswith(p) for p in frozen)))
        self.loaded = self._check(base, {n: node.get_parameter(n).value for n in self.names})
        node.add_on_set_parameters_callback(self._on_set)

    def for_run(self, scenario_file: str, values: dict[str, Any]) -> LoadedScenario:
        """A session run's scenario, validated as at start-up (ConfigError); now ``loaded``.

        ``scenario_file`` with the ``values`` of the leaves this node declares.

        The node's ROS parameters keep their start-up values: a session's runs are described
        by their orders and their bags' run_info (heli_sil.contract.run_protocol).
        """
        path = Path(scenario_file) if scenario_file else None
        key = (scenario_file, path.stat().st_mtime_ns if path is not None else 0)
        if self._base is None or self._base[0] != key:  # a session's runs share their file
            self._base = (key, load_scenario(path, check=False))
        self.loaded = self._check(self._base[1], {n: v for n, v in values.items()
                                                  if n in self.names})
        return self.loaded

    def _check(self, base: LoadedScenario, values: dict[str, Any]) -> LoadedScenario:
        loaded = with_overrides(base, {k: _plain(v) for k, v in values.items()})
        if self._validate is not None:
            self._validate(loaded)
        return loaded

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in self.names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            candidate = self._check(self.loaded, changes)
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.loaded = candidate
        if self._on_change is not None:
            self._on_change(candidate)
        return SetParametersResult(successful=True)


def _typed_override(node: Node, name: str, default: Any) -> None:
    """A params file's or --ros-args' value for ``name`` in its declared type, else refused.

    rclpy refuses an INTEGER for a DOUBLE at declare time; the CLI converts ``--param`` values
    (heli_sil.contract.parameter_types.typed), and a params file written by hand gets the same
    conversion here. rclpy keeps the overrides in ``Node._parameter_overrides`` (no public
    setter before the declaration); a value it cannot convert is refused naming the rule.
    """
    given = node._parameter_overrides.get(name)
    if given is None:
        return
    plain = _plain(given.value)
    value = typed(name, plain, default, source="parameter")
    if ros_type(value) != ros_type(plain):  # converted (an integer for a double)
        node._parameter_overrides[name] = Parameter(name, value=value)


def _plain(value: Any) -> Any:
    """ROS array values come back as array.array or numpy arrays; make them lists."""
    if isinstance(value, str | bool | int | float) or value is None:
        return value
    return list(value)
