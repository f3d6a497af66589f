"""Offline analysis of bags with MCAP readers only (no ROS graph, no rclpy)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap_ros2.reader import read_ros2_messages
from numpy.typing import NDArray

from heli_core.metrics import mean_absolute_error_deg
from heli_sil.bag import BagError
from heli_sil.graph import (
    JOINT_NAMES,
    JOINT_STATES,
    REFERENCE,
    REFERENCE_JOINTS,
    VOLTAGES,
    parse_command,
)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BagTrajectory:
    """States paired with references (and commands) by stamp."""

    stamp_ns: NDArray[np.int64]
    angles_rad: Array  # (N, 3) [theta, phi, psi]
    reference_rad: Array  # (N, 2)
    volts: Array  # (N, 2), NaN where a state has no command in the bag

    def mae_deg(self) -> tuple[float, float]:
        """(theta, psi) MAE of eq. (45), degrees."""
        mae = mean_absolute_error_deg(self.reference_rad, self.angles_rad[:, [0, 2]])
        return float(mae[0]), float(mae[1])


def mcap_file(bag: Path) -> Path:
    """The .mcap file of a bag directory (or the file itself)."""
    if bag.is_file():
        return bag
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag}: no .mcap file")
    return files[0]


def _ns(stamp: object) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)  # type: ignore[attr-defined]


def read_trajectory(bag: Path) -> BagTrajectory:
    """Pair each /joint_states sample with the /reference and /voltages of the same stamp."""
    states: dict[int, Array] = {}
    refs: dict[int, Array] = {}
    cmds: dict[int, Array] = {}
    for m in read_ros2_messages(str(mcap_file(bag)), topics=[JOINT_STATES, REFERENCE, VOLTAGES]):
        msg = m.ros_msg
        topic = m.channel.topic
        if topic == JOINT_STATES:
            index = {n: i for i, n in enumerate(msg.name)}
            states[_ns(msg.header.stamp)] = np.array([msg.position[index[n]]
                                                      for n in JOINT_NAMES])
        elif topic == REFERENCE and msg.points:
            index = {n: i for i, n in enumerate(msg.joint_names)}
            refs[_ns(msg.header.stamp)] = np.array([msg.points[0].positions[index[n]]
                                                    for n in REFERENCE_JOINTS])
        elif topic == VOLTAGES:
            volts, _ = parse_command(list(msg.name), list(msg.effort))
            stamp = _ns(msg.header.stamp)
            if volts is not None and stamp not in cmds:  # what the plant would have applied
                cmds[stamp] = np.array(volts)
    stamps = sorted(s for s in states if s in refs)
    if not stamps:
        raise BagError(f"{bag}: no {JOINT_STATES} sample has a {REFERENCE} of the same stamp")
    nan2 = np.full(2, np.nan)
    return BagTrajectory(
        stamp_ns=np.array(stamps, dtype=np.int64),
        angles_rad=np.array([states[s] for s in stamps]),
        reference_rad=np.array([refs[s] for s in stamps]),
        volts=np.array([cmds.get(s, nan2) for s in stamps]))
