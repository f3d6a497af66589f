"""ReferenceNode: publishes the circle for the run's samples, ahead of the plant, in chunks.

The reference does not depend on the plant, so it goes out ahead (``CHUNK_SAMPLES`` points per
JointTrajectory, point j for the sample at stamp + time_from_start) and is off every
sample's path: no message per sample (it was one of the graph's costs per sample). A run of
up to ``HORIZON_CHUNKS`` chunks (100 s) goes out whole at start; a longer one is kept that far
ahead of /clock, so the reliable keep-last history never holds more than the readers can take
(a run of 1000+ chunks at once would overwrite the first ones before they were delivered).
Transient local: a controller started later gets the published part too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from heli_core.scenario import LoadedScenario
from heli_sil.contract import cdr
from heli_sil.contract.graph import (
    CLOCK,
    NODE_PARAMETERS,
    NODE_READ_ONLY,
    REFERENCE,
    REFERENCE_HISTORY_DEPTH,
    REFERENCE_JOINTS,
    SampleClock,
)
from heli_sil.process import console_script
from heli_sil.ros.common import (
    MatchedPublisher,
    SampleCpu,
    declare_min_subscribers,
    graph_qos,
    run_node,
)
from heli_sil.ros.run_link import RunLink, Tally, declare_run_link
from heli_sil.ros.scenario_parameters import ScenarioParameters

CHUNK_SAMPLES = 500  # points per message (5 s): a 40 s run is 9 messages
HORIZON_CHUNKS = 20  # published ahead of the plant's clock (100 s; a lockstep run: seconds)
# The transient-local history a reader that comes late is sent (REFERENCE_HISTORY_DEPTH):
# the horizon and its top-up, never more is in flight. Not the graph's 1000: in a session each
# run publishes its circle again, and a controller started for run 100 was sent the last 1000
# chunks of earlier runs first (500,000 points: it fell 10 states behind, runs took 3x longer).
assert REFERENCE_HISTORY_DEPTH >= 2 * HORIZON_CHUNKS


class ReferenceNode(Node):
    """Publishes the scenario's CircleReference for the run, in chunks, ahead of /clock."""

    def __init__(self) -> None:
        super().__init__("reference")
        self.cpu = SampleCpu()
        self._pub = MatchedPublisher(self, self.create_publisher(
            JointTrajectory, REFERENCE, graph_qos(REFERENCE_HISTORY_DEPTH,
                                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)),
            declare_min_subscribers(self))
        self._clock_sub: Any = None  # only while a long run is not all published
        self._next, self._n, self._now = 0, 0, 0  # next sample to publish, samples, clock's
        self._params = ScenarioParameters(self, NODE_PARAMETERS["reference"],
                                          on_change=self._publish_run,
                                          read_only=NODE_READ_ONLY["reference"])
        self.tally = Tally()  # /clock left out: followed only on long runs, results without it
        if declare_run_link(self):  # a session: each run's circle goes out on its go order
            RunLink(self, self.tally, lambda order: self._params.for_run(
                order.scenario_file, order.settings(self.get_name())),
                go=lambda order: self._publish_run(self._params.loaded, restart=True))
        else:
            self._publish_run(self._params.loaded, restart=True)

    def _publish_run(self, loaded: LoadedScenario, restart: bool = False) -> None:
        """Publish the run from its first sample up to the horizon (again after a live change).

        Point j of a message is for the sample at its stamp + time_from_start. After an
        accepted parameter change the part already out is published again (controllers keep
        the newest per sample).
        """
        s = loaded.scenario
        self._samples, self._circle = SampleClock(s.sample_time_s), loaded.reference()
        self._n = s.n_samples + 1  # the state after the last step has one too
        if restart:
            self._now = 0
        self._next = 0
        self._publish_ahead()

    def _publish_ahead(self) -> None:
        """Chunks up to HORIZON_CHUNKS ahead of the clock; follow /clock while some remain."""
        until = min(self._n, self._now + HORIZON_CHUNKS * CHUNK_SAMPLES)
        while self._next < until:
            start, stop = self._next, min(self._n, self._next + CHUNK_SAMPLES)
            # arange(start, stop) * T: bit-identical to arange(n) * T of the in-process run
            pos, vel, acc = self._circle.sample(np.arange(start, stop, dtype=np.float64)
                                                * self._samples.sample_time_s)
            self._pub.publish(cdr.encode_joint_trajectory(
                self._samples.stamp_ns(start), REFERENCE_JOINTS,
                [(pos[j].tolist(), vel[j].tolist(), acc[j].tolist(), self._samples.stamp_ns(j))
                 for j in range(stop - start)]))
            self.cpu.tick(stop - start)
            self.tally.published[REFERENCE] += 1
            self._next = stop
        following = self._next < self._n
        if following and self._clock_sub is None:
            self._clock_sub = self.create_subscription(Clock, CLOCK, self._on_clock,
                                                       graph_qos(), raw=True)
        elif not following and self._clock_sub is not None:
            self.destroy_subscription(self._clock_sub)  # nothing left: off the sample path
            self._clock_sub = None

    def _on_clock(self, data: bytes) -> None:
        now = self._samples.index(cdr.leading_stamp_ns(data))
        if now >= self._now + CHUNK_SAMPLES:  # a chunk's worth later: top the horizon up
            self._now = now
            self._publish_ahead()

def main() -> int:
    """Console script ``reference_node``."""
    return run_node(ReferenceNode)


console = console_script(main)  # the console script reference_node (heli_sil.process)
