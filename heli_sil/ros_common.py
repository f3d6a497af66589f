"""rclpy helpers shared by the node shells: QoS, stamps, message conversion, main()."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from numpy.typing import NDArray
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from heli_core.config import ConfigError
from heli_sil.graph import QOS_DEPTH, split_ns

Array = NDArray[np.float64]


def graph_qos(depth: int = QOS_DEPTH) -> QoSProfile:
    """Reliable, volatile, keep-last: the QoS of every topic of the graph (heli_sil.graph)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def to_time(stamp_ns: int) -> Time:
    """builtin_interfaces/Time of a stamp in ns."""
    sec, nsec = split_ns(stamp_ns)
    return Time(sec=sec, nanosec=nsec)


def stamp_ns(t: Time) -> int:
    """Ns of a builtin_interfaces/Time."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def joint_state(stamp: int, names: Sequence[str], position: Array | None = None,
                effort: Array | None = None) -> JointState:
    """A JointState with the given stamp (ns), names and values."""
    msg = JointState()
    msg.header.stamp = to_time(stamp)
    msg.name = list(names)
    if position is not None:
        msg.position = [float(v) for v in position]
    if effort is not None:
        msg.effort = [float(v) for v in effort]
    return msg


def run_node(factory: Callable[[], Node], spin: Callable[[Node], None] | None = None) -> int:
    """Jazzy main(): init, build, spin until Ctrl-C or shutdown, clean up; exit code.

    A ConfigError while building (a rejected parameter) is reported and gives exit code 2.
    """
    rclpy.init(args=sys.argv)
    node: Node | None = None
    code = 0
    try:
        node = factory()
        if spin is None:
            rclpy.spin(node)
        else:
            spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr, flush=True)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
