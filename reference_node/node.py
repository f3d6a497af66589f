"""ReferenceNode: on /clock t_k, publish the reference for t_k and t_{k+1} (one sample ahead).

Publishing one sample ahead keeps the reference off the lockstep critical path: when the
state for t_{k+1} reaches a controller, its reference is already there. Each sample's
reference is published exactly once, stamped with its simulated time.
"""

from __future__ import annotations

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from heli_core.scenario import LoadedScenario
from heli_sil.contract import cdr
from heli_sil.contract.cdr import leading_stamp_ns
from heli_sil.contract.graph import (
    CLOCK,
    NODE_PARAMETERS,
    NODE_READ_ONLY,
    RECORDER_QOS_DEPTH,
    REFERENCE,
    REFERENCE_JOINTS,
    SampleClock,
)
from heli_sil.ros.common import (
    MatchedPublisher,
    SampleCpu,
    declare_min_subscribers,
    graph_qos,
    run_node,
)
from heli_sil.ros.params import ScenarioParameters


class ReferenceNode(Node):
    """Wires the scenario's CircleReference to /clock and /reference."""

    def __init__(self) -> None:
        super().__init__("reference")
        self._params = ScenarioParameters(self, NODE_PARAMETERS["reference"],
                                          on_change=self._apply,
                                          read_only=NODE_READ_ONLY["reference"])
        self._apply(self._params.loaded)
        self._next_index = 0
        self.cpu = SampleCpu()
        self._pub = MatchedPublisher(
            self, self.create_publisher(JointTrajectory, REFERENCE, graph_qos()),
            declare_min_subscribers(self))
        # deep queue: with a controller that ignores /reference nothing holds the plant back
        self.create_subscription(Clock, CLOCK, self._on_clock, graph_qos(RECORDER_QOS_DEPTH),
                                 raw=True)  # CDR in and out (heli_sil.contract.cdr)

    def _apply(self, loaded: LoadedScenario) -> None:
        self._reference = loaded.reference()
        self._samples = SampleClock(loaded.scenario.sample_time_s)

    def _on_clock(self, data: bytes) -> None:
        self.cpu.tick()
        k = self._samples.index(leading_stamp_ns(data))
        # every sample since the last one published, so a missed tick leaves no gap
        for j in range(self._next_index, k + 2):
            self._publish(j)
        self._next_index = max(self._next_index, k + 2)

    def _publish(self, k: int) -> None:
        pos, vel, acc = self._reference.sample(self._samples.time_s(k))
        self._pub.publish(cdr.encode_joint_trajectory(
            self._samples.stamp_ns(k), REFERENCE_JOINTS,
            [(pos.tolist(), vel.tolist(), acc.tolist(), 0)]))


def main() -> int:
    """Console script ``reference_node``."""
    return run_node(ReferenceNode)
