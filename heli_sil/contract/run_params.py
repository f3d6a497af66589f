"""What a graph run is asked for, and the parameters each node derives from it (no rclpy).

``RunRequest`` is ``heli-sil run``'s question; ``graph_spec`` the nodes it starts;
``node_parameters`` the one parameter file they all read: what the user set, and what follows
from the graph (``derived_settings``: match counts, recorded topics). Pure: the orchestrator
(tools.orchestrator) writes the file and starts the processes.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from heli_core.config import flatten
from heli_core.scenario import LoadedScenario
from heli_sil import __version__
from heli_sil.contract.graph import (
    CONTROLLERS,
    FOXGLOVE,
    NN_VOLTAGES,
    PLANT,
    RECORDER,
    REFERENCE,
    REFERENCE_NODE,
    VOLTAGES,
    GraphSpec,
    NodeDecl,
    external_controller_decl,
)
from heli_sil.contract.plant_settings import SETTINGS as PLANT_SETTINGS

# an external controller's environment: how many subscriptions its /voltages publisher must
# have matched before it publishes (docs/controller_contract.md)
MIN_SUBSCRIBERS_ENV = "HELI_SIL_MIN_SUBSCRIBERS"


@dataclass(frozen=True)
class RunRequest:
    """What ``heli-sil run`` asks for."""

    controller: str
    mode: str
    seed: int
    scenario_file: Path
    bag_dir: Path
    duration_s: float | None
    domain_id: int | None
    run_info: str
    controller_cmd: list[str] | None = None
    overrides: dict[str, object] = field(default_factory=dict)  # node parameters
    swap_to: str | None = None  # "pid" or "nnpd": started inactive, activated at swap_at_s
    swap_at_s: float | None = None  # None: a standby, for a swap through its services
    foxglove_port: int | None = None  # stream the topics to Foxglove on this port
    failure_settle_timeout_s: float = 120.0  # after a death: wait this long for the rest
    plant_linger_s: float = 60.0  # the plant's publishers stay up until the recorder drained
    remote_controller: bool = False  # the controller runs on another host: not started here
    # a rig's driver in the plant's place (the plant's topics, name, lockstep and log lines;
    # heli-sil run --plant-cmd), given the run's --ros-args --params-file like our nodes
    plant_cmd: list[str] | None = None


def write_params_file(path: Path, values: dict[str, object],
                      per_node: dict[str, dict[str, object]] | None = None) -> None:
    """A --params-file: ``values`` for every node, ``per_node`` for the named ones."""
    data: dict[str, object] = {"/**": {"ros__parameters": values}}
    for node, node_values in (per_node or {}).items():
        data[node] = {"ros__parameters": node_values}
    path.write_text(yaml.safe_dump(data, sort_keys=True))


def node_parameters(req: RunRequest, spec: GraphSpec
                    ) -> tuple[dict[str, object], dict[str, dict[str, object]]]:
    """A run's parameter file: values for every node, and each node's own ones.

    One file for all nodes; each declares what it uses (undeclared values are ignored). A
    controller started on another host (``heli-sil controller``) gets the same values.
    """
    values: dict[str, object] = {
        "scenario_file": str(req.scenario_file), "seed": req.seed, "mode": req.mode,
        "bag_dir": str(req.bag_dir), "run_info": req.run_info}
    if req.duration_s is not None:
        values["duration_s"] = req.duration_s
    # YAML reads 60 as an int, which rclpy refuses for a plant setting declared as a double
    overrides = {k: float(v) if (k in PLANT_SETTINGS and isinstance(PLANT_SETTINGS[k][0], float)
                                 and isinstance(v, int) and not isinstance(v, bool)) else v
                 for k, v in req.overrides.items()}
    values.update(overrides)
    per_node = derived_settings(spec)
    for node_values in per_node.values():  # what the user sets wins over what derives
        node_values.update({k: v for k, v in overrides.items() if k in node_values})
    topics = overrides.get("topics")
    if isinstance(topics, list) and "min_publishers" not in overrides:
        # the recorder's writer counts follow the topics it was told to record (derived for
        # the default ones, they no longer matched and the recorder refused to start)
        per_node[RECORDER.name]["min_publishers"] = [spec.writers(str(t)) for t in topics]
    if req.foxglove_port is not None:
        per_node[FOXGLOVE.name]["port"] = req.foxglove_port
    # the plant keeps its publishers up after the run until stopped: the recorder is
    # stopped first and takes what it has not taken yet (a gone writer's samples are
    # dropped from the readers' histories by Fast DDS: bags lost their last states)
    per_node[PLANT.name]["linger_s"] = req.plant_linger_s
    if req.swap_to is not None:  # the other controller waits inactive (a standby, or ...
        outgoing, incoming = (c.name for c in spec.controllers())
        per_node[incoming]["autostart"] = "inactive"
        if req.swap_at_s is not None:  # ... the scheduled swap, done by the controllers
            # themselves at the sample boundary)
            per_node[incoming]["swap.activate_at_s"] = req.swap_at_s
            per_node[outgoing]["swap.deactivate_at_s"] = req.swap_at_s
    return values, per_node


def external_controller_env(spec: GraphSpec, controller: NodeDecl, params: Path
                            ) -> dict[str, str]:
    """What a user's controller finds in its environment (docs/controller_contract.md).

    The run's parameter file, and how many readers its /voltages has, to wait for before it
    publishes.
    """
    return {"HELI_SIL_PARAMS_FILE": str(params),
            MIN_SUBSCRIBERS_ENV: str(spec.readers(VOLTAGES, controller))}


def graph_spec(req: RunRequest) -> GraphSpec:
    """The nodes a run starts (heli_sil.contract.graph): the active controller first."""
    active = (external_controller_decl() if req.controller_cmd is not None
              else CONTROLLERS[req.controller])
    nodes = [RECORDER, REFERENCE_NODE, active, PLANT]
    if req.swap_to is not None:
        nodes.insert(3, CONTROLLERS[req.swap_to])
    if req.foxglove_port is not None:
        nodes.append(FOXGLOVE)
    return GraphSpec(tuple(nodes))


def derived_settings(spec: GraphSpec) -> dict[str, dict[str, object]]:
    """Each node's settings that follow from the graph: match counts, recorded topics.

    A publisher holds its first messages until all its readers are matched: a count short
    of them would let state 0 or reference 0 miss a controller, and the plant would wait.
    """
    counts: dict[str, dict[str, object]] = {d.name: {} for d in spec.nodes}
    counts[PLANT.name] = dict(spec.plant_counts())
    counts[REFERENCE_NODE.name] = {"min_subscribers": spec.readers(REFERENCE, REFERENCE_NODE)}
    for d in spec.controllers():
        if d.holds_first_messages:  # ours; a user's controller has its own rule
            counts[d.name] = {"min_subscribers": spec.readers(VOLTAGES, d),
                              "min_nn_subscribers": spec.readers(NN_VOLTAGES, d)}
    counts[RECORDER.name]["topics"] = spec.recorded()
    counts[RECORDER.name]["min_publishers"] = [spec.writers(t) for t in spec.recorded()]
    if FOXGLOVE in spec.nodes:
        counts[FOXGLOVE.name]["topics"] = spec.streamed()
    return counts


def run_info(loaded: LoadedScenario, seed: int, **extra: object) -> str:
    """What a bag stores about its run (JSON): version, seed, scenario values, parameters."""
    info = {"heli_sil_version": __version__, "seed": seed, "scenario_file": str(loaded.path),
            "scenario": flatten(loaded.scenario), "parameter_set": loaded.parameters.name,
            "parameters": dataclasses.asdict(loaded.parameters.params), **extra}
    return json.dumps(info, sort_keys=True)
