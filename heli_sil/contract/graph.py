"""The graph's interface: topics, message types, QoS, joint names and stamps (no rclpy).

This is the contract any controller node must meet (docs/graph.md):

| topic | type | who publishes | content |
|---|---|---|---|
| /clock | rosgraph_msgs/Clock | plant | simulated time t_k |
| /joint_states | sensor_msgs/JointState | plant | position [pitch, roll, yaw] rad at t_k |
| /reference | trajectory_msgs/JointTrajectory | reference | one point for [pitch, yaw] |
| /voltages | sensor_msgs/JointState | controller | effort [front, rear] V, stamp of the state |
| /nnpd/nn_voltages | sensor_msgs/JointState | NNPD | NN's part of each motor's command |
| /heli_plant/run_summary | std_msgs/String | plant | JSON of the run's RunSummary, at its end |

All topics but /reference and /heli_plant/run_summary (transient local) are reliable,
volatile, keep-last 1000: a reliable publisher serves reliable and
best-effort subscribers alike. A reliable keep-last writer overwrites samples a slow reader has
not acknowledged, so the depth is the slack the slowest reader (the recorder) has: 1000 samples,
10 s in real time, about 1.4 s of a lockstep run (a loaded 2-core machine was seen to put the
recorder about 300 samples behind). Waiting for acknowledgements instead is no option: Fast DDS
readers acknowledge on heartbeats, every few seconds. A bag with gaps says so when analysed.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

CLOCK = "/clock"
JOINT_STATES = "/joint_states"
REFERENCE = "/reference"
VOLTAGES = "/voltages"
NN_VOLTAGES = "/nnpd/nn_voltages"
DIAGNOSTICS = "/diagnostics"
# every rclpy node's parameter changes (rcl_interfaces/ParameterEvent): recorded, so that a
# bag says when a controller's gains changed mid-run (issue 38); their own stamp is the
# node's wall clock, so the recorder writes them at the last sample's stamp
PARAMETER_EVENTS = "/parameter_events"
GAIN_PARAMETER = "lqr.gain"  # a controller's LQR gain, derived: rewritten after each redesign
# the plant's account of each run (heli_sil.contract.run_summary.RunSummary as JSON), published
# once at the run's end; transient local, keep-last 1: a reader that comes late gets it too
RUN_SUMMARY = "/heli_plant/run_summary"

TOPIC_TYPES = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    REFERENCE: "trajectory_msgs/msg/JointTrajectory",
    VOLTAGES: "sensor_msgs/msg/JointState",
    NN_VOLTAGES: "sensor_msgs/msg/JointState",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    RUN_SUMMARY: "std_msgs/msg/String",
    PARAMETER_EVENTS: "rcl_interfaces/msg/ParameterEvent",
}
# The topics whose messages carry no stamp and come after a run's samples: the recorder and
# the Foxglove bridge leave them out (what the run did is the bag itself)
UNSTAMPED = frozenset({RUN_SUMMARY})
STAMPED_TOPICS = sorted(set(TOPIC_TYPES) - UNSTAMPED - {PARAMETER_EVENTS})  # the bridge's
RECORDED_TOPICS = [*STAMPED_TOPICS, PARAMETER_EVENTS]  # a recorder's default


def require_known_topics(topics: Sequence[str]) -> None:
    """Refuse a topic the graph contract has no type for (ValueError, naming them)."""
    if unknown := [t for t in topics if t not in TOPIC_TYPES]:
        raise ValueError(f"no known type for topic(s) {unknown}")

JOINT_NAMES = ("pitch", "roll", "yaw")  # = q order [theta, phi, psi]
REFERENCE_JOINTS = ("pitch", "yaw")
MOTOR_NAMES = ("front_motor", "rear_motor")

QOS_DEPTH = 1000  # every endpoint: reliable, volatile, keep-last this many (see above)
RECORDER_QOS_DEPTH = 1000
# /reference's transient-local history: what a reader that comes late is sent (the reference
# node's horizon and its top-up; reference_node says why it is not QOS_DEPTH)
REFERENCE_HISTORY_DEPTH = 40
# topics whose publisher keeps its history for readers that come late (transient local), and
# that history's depth; every other topic is volatile, QOS_DEPTH
LATCHED: dict[str, int] = {REFERENCE: REFERENCE_HISTORY_DEPTH, RUN_SUMMARY: 1}
# topics no node of the graph reads, and the tool that does (docs/graph.md's table)
# (/heli_plant/run_summary: any ROS tool's; `heli-sil run` reads the same summary from the
# file the plant writes for it, contract.run_summary)
TOOL_READERS: dict[str, str] = {RUN_SUMMARY: "any tool (`heli-sil topic echo`)"}
TOOL_WRITERS: dict[str, str] = {PARAMETER_EVENTS: "every node (rclpy, at each declare or set)"}


class Role(enum.Enum):
    """What a node is to the graph; the order is the start order (the plant last)."""

    RECORDER = 0
    BRIDGE = 1
    REFERENCE = 2
    CONTROLLER = 3
    PLANT = 4


@dataclass(frozen=True)
class NodeDecl:
    """One node of the graph, declared once: everything else derives from these.

    ``publishes``/``subscribes`` list topics; a recorder or bridge subscribes to whatever the
    graph publishes (``ALL_PUBLISHED``). ``parameters`` are the prefixes of the scenario
    settings the node declares, ``read_only`` those it cannot change at run time. ``law`` names
    a controller's law (heli_core.law).
    """

    name: str
    executable: str | None  # console script in the environment's bin; None: given by the user
    role: Role
    publishes: tuple[str, ...] = ()
    subscribes: tuple[str, ...] = ()
    parameters: tuple[str, ...] = ()
    read_only: tuple[str, ...] = ()
    law: str | None = None
    holds_first_messages: bool = True  # publishes only once its readers are matched


ALL_PUBLISHED = "*"

_PLANT_SETTINGS = ("parameter_set", "sample_time_s", "substeps", "duration_s",
                   "saturation_volts", "initial_posture_deg", "seed", "mass_step.",
                   "disturbance.", "friction.")

PLANT = NodeDecl("heli_plant", "heli_plant_node", Role.PLANT,
                 publishes=(CLOCK, JOINT_STATES, DIAGNOSTICS, RUN_SUMMARY),
                 subscribes=(VOLTAGES,),
                 parameters=_PLANT_SETTINGS, read_only=_PLANT_SETTINGS)
REFERENCE_NODE = NodeDecl("reference", "reference_node", Role.REFERENCE,
                          # /clock only on runs longer than its horizon (reference_node)
                          publishes=(REFERENCE,), subscribes=(CLOCK,),
                          # seed: the excitation's multi-sine phases (heli_core.excitation)
                          parameters=("reference.", "initial_posture_deg", "sample_time_s",
                                      "duration_s", "seed"),
                          read_only=("sample_time_s", "duration_s"))
RECORDER = NodeDecl("recorder", "heli_recorder", Role.RECORDER, subscribes=(ALL_PUBLISHED,),
                    holds_first_messages=False)
FOXGLOVE = NodeDecl("foxglove_bridge", "heli_foxglove_bridge", Role.BRIDGE,
                    subscribes=(ALL_PUBLISHED,), holds_first_messages=False)


def controller_decl(law: str, extra_publishes: tuple[str, ...] = (),
                    read_only: tuple[str, ...] = ()) -> NodeDecl:
    """The declaration of our controller node for ``law`` (heli_core.law.LAWS)."""
    return NodeDecl(f"{law}_controller", f"{law}_controller_node", Role.CONTROLLER,
                    publishes=(VOLTAGES, DIAGNOSTICS, *extra_publishes),
                    # its own /voltages subscription: it watches who answered (bumpless swap)
                    subscribes=(JOINT_STATES, REFERENCE, VOLTAGES),
                    parameters=("lqr.", f"{law}.", "sample_time_s", "saturation_volts",
                                "parameter_set", "seed"),
                    read_only=("sample_time_s", "parameter_set", "seed", *read_only), law=law)


def external_controller_decl() -> NodeDecl:
    """A user's controller (``--controller-cmd``): the contract only asks /joint_states."""
    return NodeDecl("external_controller", None, Role.CONTROLLER, publishes=(VOLTAGES,),
                    subscribes=(JOINT_STATES,), holds_first_messages=False)


CONTROLLERS: dict[str, NodeDecl] = {
    "pid": controller_decl("pid"),
    "nnpd": controller_decl("nnpd", extra_publishes=(NN_VOLTAGES,),
                            read_only=("nnpd.n_hidden", "nnpd.initial_input_weight_scale",
                                       "nnpd.initial_output_weight_scale")),
}
NODES: dict[str, NodeDecl] = {d.name: d for d in (PLANT, REFERENCE_NODE, RECORDER, FOXGLOVE,
                                                  *CONTROLLERS.values())}
NODE_PARAMETERS: dict[str, tuple[str, ...]] = {n: d.parameters for n, d in NODES.items()
                                               if d.parameters}
NODE_READ_ONLY: dict[str, tuple[str, ...]] = {n: d.read_only for n, d in NODES.items()
                                              if d.parameters}


@dataclass(frozen=True)
class GraphSpec:
    """The nodes of one run and what follows from them: reader counts, orders, topics."""

    nodes: tuple[NodeDecl, ...]

    def published(self) -> list[str]:
        """Every topic some node of this run publishes."""
        return sorted({t for d in self.nodes for t in d.publishes})

    def recorded(self) -> list[str]:
        """What the recorder records: every published topic but /clock and the run summary.

        The states' stamps give /clock again (``ros2 bag play --clock`` makes it from a bag);
        the summary comes after the run's last sample and has no stamp (what the run did is
        the bag itself; the orchestrator prints the summary's line).
        """
        return [*(t for t in self.published() if t != CLOCK and t not in UNSTAMPED),
                PARAMETER_EVENTS]

    def streamed(self) -> list[str]:
        """What the Foxglove bridge shows: every published topic but the run summary."""
        return [t for t in self.published() if t not in UNSTAMPED]

    def readers(self, topic: str, besides: NodeDecl | None = None) -> int:
        """How many nodes of this run subscribe to ``topic`` (other than ``besides``)."""
        return sum(1 for d in self.nodes if d is not besides and (
            topic in d.subscribes or (ALL_PUBLISHED in d.subscribes and topic in (
                self.recorded() if d.role is Role.RECORDER else self.published()))))

    def sample_readers(self, topic: str, besides: NodeDecl | None = None) -> int:
        """The readers that take ``topic`` at every sample.

        Those of ``readers``, but the reference on /clock: it follows /clock only on runs
        longer than its horizon (its first horizon goes out at start: reference_node).
        """
        return self.readers(topic, besides) - (topic == CLOCK and REFERENCE_NODE in self.nodes)

    def writers(self, topic: str) -> int:
        """How many nodes of this run publish ``topic``."""
        return sum(1 for d in self.nodes if topic in d.publishes)

    def start_order(self) -> list[NodeDecl]:
        """Readers before writers, so no first message waits long: the plant last."""
        return sorted(self.nodes, key=lambda d: d.role.value)

    def stop_order(self) -> list[NodeDecl]:
        """The plant first (it ends the run), the recorder last (it drains)."""
        return sorted(self.nodes, key=lambda d: -d.role.value)

    def controllers(self) -> list[NodeDecl]:
        """The controller nodes of this run."""
        return [d for d in self.nodes if d.role is Role.CONTROLLER]

    def plant_counts(self) -> dict[str, int]:
        """The matched endpoints the plant waits for before state 0 (its readiness).

        Every reader of /joint_states, the readers that follow /clock at every sample (not the
        reference: ``sample_readers``), every writer of /voltages.
        """
        return {"min_subscribers": self.readers(JOINT_STATES, PLANT),
                "min_clock_subscribers": self.sample_readers(CLOCK, PLANT),
                "min_command_publishers": self.writers(VOLTAGES)}


# The smallest graph a plant runs in: the reference and one controller, started by hand
# (README, "The ROS 2 graph"). The plant's default readiness counts are this graph's; the
# orchestrator sets those of the graph it starts (tools.orchestrator.derived_settings).
HAND_STARTED = GraphSpec((REFERENCE_NODE, CONTROLLERS["pid"], PLANT))


def topic_table_markdown() -> str:
    """The topic table of docs/graph.md, derived from the declarations (a test compares)."""
    every = GraphSpec((PLANT, REFERENCE_NODE, *CONTROLLERS.values(), RECORDER))
    lines = ["| topic | type | published by | subscribed by | QoS |", "|---|---|---|---|---|"]
    for topic in TOPIC_TYPES:
        pubs = [d.name for d in every.nodes if topic in d.publishes]
        subs = [d.name for d in every.nodes if topic in d.subscribes or (
            d is RECORDER and topic in every.recorded())]
        durability, depth = (("transient local", LATCHED[topic]) if topic in LATCHED
                             else ("volatile", QOS_DEPTH))
        readers = ", ".join(subs) or TOOL_READERS.get(topic, "(any tool)")
        pubs = pubs or [TOOL_WRITERS.get(topic, "")]
        lines.append(f"| `{topic}` | `{TOPIC_TYPES[topic]}` | {', '.join(pubs)} | {readers} | "
                     f"reliable, {durability}, keep-last {depth} |")
    return "\n".join(lines)


# What the plant logs, once per landing, when the motors are off (command timeout) and the
# body has come to rest on its table: the safe state the orchestrator waits for after a death
# (it learns it from the plant's /diagnostics key ``resting``; this text is for people).
RESTING_MARK = "the body rests on the lower stop"



@dataclass(frozen=True)
class SampleClock:
    """Sample index <-> stamp: t_k = k T exactly as the in-process runner computes it."""

    sample_time_s: float

    @property
    def sample_ns(self) -> int:
        """T in nanoseconds."""
        return int(round(self.sample_time_s * 1e9))

    def stamp_ns(self, k: int) -> int:
        """Stamp of sample k."""
        return k * self.sample_ns

    def index(self, stamp_ns: int) -> int:
        """Sample index of a stamp (nearest)."""
        return int(round(stamp_ns / self.sample_ns))

    def time_s(self, k: int) -> float:
        """t_k as a float, bit-identical to numpy.arange(n) * T."""
        return float(k * self.sample_time_s)


def split_ns(stamp_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of builtin_interfaces/Time."""
    return stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000


def stamp_ns(stamp: Any) -> int:
    """Ns of a builtin_interfaces/Time, from rclpy or from a bag decoder (sec, nanosec)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def parse_command(names: list[str], effort: list[float]
                  ) -> tuple[tuple[float, float] | None, str]:
    """[V_front, V_rear] from a /voltages message, or (None, reason) to reject it.

    Reasons: ``names`` (not exactly front_motor and rear_motor), ``length`` (effort not one
    value per name), ``non_finite`` (NaN or inf). Names may come in either order.
    """
    if sorted(names) != sorted(MOTOR_NAMES) or len(names) != len(MOTOR_NAMES):
        return None, "names"
    if len(effort) != len(names):
        return None, "length"
    values = dict(zip(names, effort, strict=True))
    front, rear = float(values[MOTOR_NAMES[0]]), float(values[MOTOR_NAMES[1]])
    if not (math.isfinite(front) and math.isfinite(rear)):
        return None, "non_finite"
    return (front, rear), ""


def parse_state(names: list[str], position: list[float]) -> tuple[Any, str]:
    """[theta, phi, psi] from a /joint_states message, or (None, reason) to refuse it.

    Reasons: ``names`` (pitch, roll and yaw not all there, or lengths differ) and
    ``non_finite`` (NaN or inf: a controller must not turn a broken state into a command).
    """
    angles = by_name(names, position, JOINT_NAMES)
    if angles is None:
        return None, "names"
    if not all(math.isfinite(v) for v in angles):
        return None, "non_finite"
    return angles, ""


def node_parameter_values(flat_scenario: dict[str, object]) -> dict[str, dict[str, object]]:
    """{node: {parameter: value}} for a flattened scenario (heli_core.config.flatten)."""
    return {node: {k: v for k, v in flat_scenario.items()
                   if any(k.startswith(p) for p in prefixes)}
            for node, prefixes in NODE_PARAMETERS.items()}


@functools.lru_cache(maxsize=64)
def name_order(names: tuple[str, ...], wanted: tuple[str, ...]) -> tuple[int, ...] | None:
    """Where each of ``wanted`` sits in ``names``, None if one is missing.

    Cached per layout: a graph or a bag repeats a handful of them thousands of times.
    """
    index = {n: i for i, n in enumerate(names)}
    return None if any(w not in index for w in wanted) else tuple(index[w] for w in wanted)


def by_name(names: Sequence[str], values: Any, wanted: tuple[str, ...]) -> Any:
    """``values`` in the order of ``wanted``, matched by name, as a float array.

    None when a name is missing or the lengths differ: messages may list joints in any order.
    """
    import numpy as np
    order = name_order(tuple(names), wanted)
    if order is None or len(values) != len(names):
        return None
    return np.array([values[i] for i in order], dtype=float)
