"""The graph's interface: topics, message types, QoS, joint names and stamps (no rclpy).

This is the contract any controller node must meet (docs/graph.md):

| topic | type | who publishes | content |
|---|---|---|---|
| /clock | rosgraph_msgs/Clock | plant | simulated time t_k |
| /joint_states | sensor_msgs/JointState | plant | position [pitch, roll, yaw] rad at t_k |
| /reference | trajectory_msgs/JointTrajectory | reference | one point for [pitch, yaw] |
| /voltages | sensor_msgs/JointState | controller | effort [front, rear] V, stamp of the state |
| /nnpd/nn_voltages | sensor_msgs/JointState | NNPD | NN's part of each motor's command |

All topics are reliable, volatile, keep-last 1000: a reliable publisher serves reliable and
best-effort subscribers alike. A reliable keep-last writer overwrites samples a slow reader has
not acknowledged, so the depth is the slack the slowest reader (the recorder) has: 1000 samples,
10 s in real time, about 1.4 s of a lockstep run (a loaded 2-core machine was seen to put the
recorder about 300 samples behind). Waiting for acknowledgements instead is no option: Fast DDS
readers acknowledge on heartbeats, every few seconds. A bag with gaps says so when analysed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

CLOCK = "/clock"
JOINT_STATES = "/joint_states"
REFERENCE = "/reference"
VOLTAGES = "/voltages"
NN_VOLTAGES = "/nnpd/nn_voltages"
DIAGNOSTICS = "/diagnostics"

TOPIC_TYPES = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    REFERENCE: "trajectory_msgs/msg/JointTrajectory",
    VOLTAGES: "sensor_msgs/msg/JointState",
    NN_VOLTAGES: "sensor_msgs/msg/JointState",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}

JOINT_NAMES = ("pitch", "roll", "yaw")  # = q order [theta, phi, psi]
REFERENCE_JOINTS = ("pitch", "yaw")
MOTOR_NAMES = ("front_motor", "rear_motor")

# Scenario settings each node declares as parameters (prefixes of the dotted names) and which
# of them are fixed at start-up. The plant's scenario is fixed for a run; the controllers' gains
# and hyperparameters can be set live (except what changes the law's state layout).
NODE_PARAMETERS: dict[str, tuple[str, ...]] = {
    "heli_plant": ("parameter_set", "sample_time_s", "substeps", "duration_s",
                   "saturation_volts", "initial_posture_deg", "seed", "mass_step.",
                   "disturbance.", "friction."),
    "reference": ("reference.", "initial_posture_deg", "sample_time_s"),
    "pid_controller": ("lqr.", "pid.", "sample_time_s", "saturation_volts", "parameter_set",
                       "seed"),
    "nnpd_controller": ("lqr.", "nnpd.", "sample_time_s", "saturation_volts", "parameter_set",
                        "seed"),
}
NODE_READ_ONLY: dict[str, tuple[str, ...]] = {
    "heli_plant": NODE_PARAMETERS["heli_plant"],
    "reference": ("sample_time_s",),
    "pid_controller": ("sample_time_s", "parameter_set", "seed"),
    "nnpd_controller": ("sample_time_s", "parameter_set", "seed", "nnpd.n_hidden",
                        "nnpd.initial_input_weight_scale"),
}

# What the plant logs, once per landing, when the motors are off (command timeout) and the
# body has come to rest on its table: the safe state the orchestrator waits for after a death.
RESTING_MARK = "the body rests on the lower stop"

QOS_DEPTH = 1000
RECORDER_QOS_DEPTH = 1000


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


def by_name(names: list[str], values: Any, wanted: tuple[str, ...]) -> Any:
    """``values`` in the order of ``wanted``, matched by name, as a float array.

    None when a name is missing or the lengths differ: messages may list joints in any order.
    """
    import numpy as np
    if len(values) != len(names):
        return None
    index = {n: i for i, n in enumerate(names)}
    if any(w not in index for w in wanted):
        return None
    return np.array([values[index[w]] for w in wanted], dtype=float)
