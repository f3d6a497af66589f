"""A controller node's parameters: the scenario's, the LQR design they give, its own settings.

The scenario's leaves (``lqr.*``, the law's, ...) are declared by ScenarioParameters and
validated by a design: a set whose weights give no valid LQR design is rejected with the
reason. The resulting gain is a read-only parameter of its own (``lqr.gain``, read it with a
parameter get), rewritten after each accepted set. The node's own settings (``autostart``,
``activation_timeout_s``, ``swap.*``, ...) are read-only and checked here once.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from heli_core.config import ConfigError
from heli_core.design import Design, checked_design
from heli_core.law import ControlLaw, Controller, make_law
from heli_core.scenario import LoadedScenario, Scenario
from heli_core.seeding import rng_streams
from heli_core.signals import Array
from heli_sil.contract.answering import SwapTimes
from heli_sil.contract.graph import GAIN_PARAMETER, NODE_PARAMETERS, NODE_READ_ONLY
from heli_sil.contract.run_protocol import RunOrder
from heli_sil.ros.common import declare_min_subscribers, declare_settings
from heli_sil.ros.run_link import declare_run_link
from heli_sil.ros.scenario_parameters import ScenarioParameters

AUTOSTART = ("active", "inactive", "unconfigured")  # lifecycle states a controller reaches
# The node's own settings, read-only parameters: name -> (default, description).
SETTINGS: dict[str, tuple[object, str]] = {
    "autostart": ("active", "lifecycle state to reach at start: active, inactive or "
                  "unconfigured"),
    "activation_timeout_s": (5.0, "activation through the lifecycle service waits this long "
                             "for min_subscribers matched /voltages subscriptions, else the "
                             "transition fails [unit: s]"),
    "min_nn_subscribers": (0, "hold /nnpd/nn_voltages until this many subscriptions are "
                           "matched (the orchestrator sets its readers: the recorder)"),
    # the scheduled swap: each controller changes its own state at the sample boundary, so
    # it is deterministic in lockstep and the plant knows nothing of controllers
    **{f"swap.{what}_at_s": (-1.0, f"{what} this controller at the first state at or after "
                             "this simulated time (negative: never) [unit: s]")
       for what in ("activate", "deactivate")},
    # a controller started on its own on another host (heli-sil controller) ends with the
    # run: once the plant it answered has left the graph
    "exit_when_plant_leaves": (False, "end (exit 0) once the /joint_states publisher that was "
                               "matched has gone: the plant's run is over"),
}


class ControllerParameters:
    """Declares a ``kind`` controller's parameters on ``node``; keeps the scenario, its design.

    ``on_redesign(law, scenario)`` is called after an accepted live set, before the gain
    parameter is rewritten: the node gives its controller the law with the new gains there.
    """

    def __init__(self, node: Node, kind: str,
                 on_redesign: Callable[[ControlLaw, Scenario], None]) -> None:
        self._node, self.kind = node, kind
        self._on_redesign = on_redesign
        name = node.get_name()
        self._scenario = ScenarioParameters(
            node, NODE_PARAMETERS[name], on_change=self._redesign, validate=self._try_design,
            read_only=NODE_READ_ONLY[name])
        self.design: Design = self._candidate
        self._setting_gain = False
        node.declare_parameter(GAIN_PARAMETER, self._gain_list(), ParameterDescriptor(
            description="LQR gain K (2x8, row-major: V_front then V_rear; columns theta, phi, "
                        "psi, dtheta, dphi, dpsi, int_theta, int_psi), derived from lqr.* "
                        "[unit: V per state unit]"))
        node.add_on_set_parameters_callback(self._guard_gain)
        self.session = declare_run_link(node)
        self.min_subscribers = declare_min_subscribers(node)
        p = declare_settings(node, SETTINGS)
        self.autostart = p["autostart"]
        if self.autostart not in AUTOSTART:
            raise ConfigError(f"autostart must be active, inactive or unconfigured, "
                              f"got {self.autostart!r}")
        self.activation_timeout_s = float(p["activation_timeout_s"])
        if not np.isfinite(self.activation_timeout_s) or self.activation_timeout_s <= 0:
            raise ConfigError(f"activation_timeout_s must be a finite number > 0, "
                              f"got {self.activation_timeout_s}")
        self.min_nn_subscribers = int(p["min_nn_subscribers"])
        self.swap = _swap_times(p)
        self.exit_when_plant_leaves = bool(p["exit_when_plant_leaves"])

    @property
    def loaded(self) -> LoadedScenario:
        """The scenario as the parameters currently say (or the session's run)."""
        return self._scenario.loaded

    def make_controller(self, first_angles: Array) -> Controller:
        """The law with the current design and its state, from a run's first state."""
        s = self.loaded.scenario
        return Controller(make_law(self.kind, self.design, s), first_angles,
                          rng_streams(s.seed)[1])

    def for_run(self, order: RunOrder) -> tuple[str, SwapTimes]:
        """A session run's design; (its lifecycle state, active or inactive; its swap)."""
        settings = order.settings(self._node.get_name())
        autostart = settings.get("autostart", SETTINGS["autostart"][0])
        if autostart not in ("active", "inactive"):
            raise ConfigError(f"autostart must be active or inactive in a session, "
                              f"got {autostart!r}")
        self._scenario.for_run(order.scenario_file, settings)  # validated by a design
        self.design = self._candidate
        self._set_gain_parameter()
        return autostart, _swap_times(settings)

    def _gain_list(self) -> list[float]:
        return [float(v) for v in self.design.lqr.k.reshape(-1)]

    def _guard_gain(self, params: list[Parameter]) -> SetParametersResult:
        if any(p.name == GAIN_PARAMETER for p in params) and not self._setting_gain:
            return SetParametersResult(
                successful=False, reason=f"{GAIN_PARAMETER} is derived from lqr.q_weights, "
                "lqr.q_state_order and lqr.r_weights; set those instead")
        return SetParametersResult(successful=True)

    def _try_design(self, loaded: LoadedScenario) -> None:
        """Validation of a candidate scenario: it must give a valid design."""
        self._candidate = checked_design(loaded)

    def _redesign(self, loaded: LoadedScenario) -> None:
        self.design = self._candidate
        self._on_redesign(make_law(self.kind, self.design, loaded.scenario), loaded.scenario)
        self._set_gain_parameter()
        self._node.get_logger().info("parameters changed: gains redesigned")

    def _set_gain_parameter(self) -> None:
        self._setting_gain = True
        try:
            self._node.set_parameters([Parameter(GAIN_PARAMETER, value=self._gain_list())])
        finally:
            self._setting_gain = False



def _swap_times(values: Mapping[str, object]) -> SwapTimes:
    """The scheduled swap ``values`` set (a setting they lack: its default, SETTINGS)."""
    def at_s(key: str) -> float:
        return float(values.get(key, SETTINGS[key][0]))  # type: ignore[arg-type]
    return SwapTimes(at_s("swap.activate_at_s"), at_s("swap.deactivate_at_s"))
