"""ReferenceNode: publishes the circle for every sample of the run, at start, in chunks.

The reference does not depend on the plant, so it goes out once (``CHUNK_SAMPLES`` points per
JointTrajectory, point j for the sample at stamp + time_from_start) and is off every
sample's path: no /clock to follow, no message per sample (it was one of the graph's costs
per sample). Transient local: a controller started later gets the run too.
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from trajectory_msgs.msg import JointTrajectory

from heli_core.scenario import LoadedScenario
from heli_sil.contract import cdr
from heli_sil.contract.graph import (
    NODE_PARAMETERS,
    NODE_READ_ONLY,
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

CHUNK_SAMPLES = 500  # points per message (5 s): a 40 s run is 9 messages

class ReferenceNode(Node):
    """Publishes the scenario's CircleReference for the whole run, in chunks."""

    def __init__(self) -> None:
        super().__init__("reference")
        self.cpu = SampleCpu()
        self._pub = MatchedPublisher(self, self.create_publisher(
            JointTrajectory, REFERENCE, graph_qos(durability=DurabilityPolicy.TRANSIENT_LOCAL)),
            declare_min_subscribers(self))
        self._params = ScenarioParameters(self, NODE_PARAMETERS["reference"],
                                          on_change=self._publish_run,
                                          read_only=NODE_READ_ONLY["reference"])
        self._publish_run(self._params.loaded)

    def _publish_run(self, loaded: LoadedScenario) -> None:
        """The reference of every sample of the run, CHUNK_SAMPLES points a message.

        Point j of a message is for the sample at its stamp + time_from_start. Published
        again whole after an accepted parameter change (controllers keep the newest per
        sample); transient local, so a controller that joins later still gets the run.
        """
        s = loaded.scenario
        clock = SampleClock(s.sample_time_s)
        n = s.n_samples + 1  # the state after the last step has one too
        pos, vel, acc = loaded.reference().sample(np.arange(n, dtype=np.float64)
                                                  * s.sample_time_s)
        for start in range(0, n, CHUNK_SAMPLES):
            stop = min(n, start + CHUNK_SAMPLES)
            self._pub.publish(cdr.encode_joint_trajectory(
                clock.stamp_ns(start), REFERENCE_JOINTS,
                [(pos[k].tolist(), vel[k].tolist(), acc[k].tolist(),
                  clock.stamp_ns(k - start)) for k in range(start, stop)]))
            self.cpu.tick(stop - start)


def main() -> int:
    """Console script ``reference_node``."""
    return run_node(ReferenceNode)
