"""A minimal rig "driver" for the identification's dress rehearsal (tests/test_identify_graph.py).

It takes the plant node's place in a graph (``heli-sil excite --plant-cmd``) as a real rig's
driver would: it publishes /clock and /joint_states (encoder angles) with standard messages,
takes /voltages, and answers in lockstep (serialised with the project's CDR codecs, the
same bytes as rclpy's, for speed). What it simulates is not the plant node: the rig
of the run's parameter set integrated at 1 kHz (RK4, 1 ms sub-steps; the plant node uses
2.5 ms), the scenario's disturbance, and encoders quantised at the resolution Quanser states
for this rig: 4096 counts/rev in quadrature for elevation and pitch (our roll), 8192 for
travel (Quanser 3 DOF Helicopter specifications, as listed by the distributor Yottavolt,
https://www.yottavolt.com/shop/3-dof-helicopter/, and Quanser's 2007 configuration file,
MODEL_NOTES §3).
"""

import math
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from heli_core import kernels
from heli_core.model import Rig
from heli_core.plant import draw_disturbance, saturate
from heli_core.seeding import rng_streams
from heli_sil.contract import cdr
from heli_sil.contract import graph as g
from heli_sil.ros.common import graph_qos, make_executor
from heli_sil.ros.scenario_parameters import ScenarioParameters

COUNTS_PER_REV = np.array([4096.0, 4096.0, 8192.0])  # elevation, pitch (roll), travel
SUBSTEPS = 10  # 1 kHz inside a 100 Hz sample
LINGER_S = 1.0  # after the last sample, before exiting


def quantise(q: np.ndarray) -> np.ndarray:
    """What the encoders read: the angle in whole counts."""
    step = 2 * math.pi / COUNTS_PER_REV
    return np.round(q / step) * step


class Driver(Node):
    def __init__(self) -> None:
        super().__init__(g.PLANT.name)
        loaded = ScenarioParameters(self, g.PLANT.parameters, read_only=g.PLANT.read_only).loaded
        self.s = loaded.scenario
        self.cfg = loaded.plant_config()
        self.c = kernels.constants(Rig.from_params(self.cfg.params), self.cfg.friction)
        self.stops = self.cfg.stops
        self.rng = rng_streams(self.s.seed)[0]
        qos = graph_qos()
        self.state_pub = self.create_publisher(JointState, g.JOINT_STATES, qos)
        self.clock_pub = self.create_publisher(Clock, g.CLOCK, qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, g.DIAGNOSTICS, qos)
        self.commands: dict[int, np.ndarray] = {}
        self.create_subscription(JointState, g.VOLTAGES, self.on_command, qos, raw=True)
        self.encoder = cdr.JointStateEncoder(g.JOINT_NAMES, "position")

    def on_command(self, data: bytes) -> None:
        msg = cdr.decode_joint_state(data)
        volts, _ = g.parse_command(list(msg.name), list(msg.effort))
        if volts is not None:
            self.commands[msg.stamp_ns] = np.array(volts)

    def run(self) -> None:
        executor = make_executor()  # the nodes' own (one, not rclpy.spin_once's per call)
        executor.add_node(self)
        while self.state_pub.get_subscription_count() < 2 or \
                self.count_publishers(g.VOLTAGES) < 1:
            executor.spin_once(timeout_sec=0.1)
        dt = self.s.sample_time_s
        n = self.s.n_samples
        self.get_logger().info(f"graph ready; running {n} samples in lockstep (rig driver)")
        x = np.zeros((1, 6))
        x[0, :3] = np.deg2rad(self.s.initial_posture_deg)
        last = np.zeros(2)
        for k in range(n):
            stamp = int(round(k * dt * 1e9))
            self.state_pub.publish(self.encoder.encode(stamp, quantise(x[0, :3]).tolist()))
            self.clock_pub.publish(cdr.encode_clock(stamp))
            for _ in range(100):  # 5 s at most, then the last command is held
                if stamp in self.commands:
                    break
                executor.spin_once(timeout_sec=0.05)
            last = self.commands.pop(stamp, last)
            u = saturate(last, self.cfg.saturation_volts).reshape(1, 2)
            d = draw_disturbance(self.cfg, self.rng).reshape(1, 3)
            kernels.step(self.c, self.stops.lower, self.stops.upper, x, u, d, dt / SUBSTEPS,
                         SUBSTEPS)
        self.get_logger().info(f"done: {n} states (rig driver, 1 kHz, quantised encoders)")
        # a driver ends its run by exiting (heli-sil run --plant-cmd): first a linger, so
        # that every reader (the recorder) has taken the last states and clocks
        linger_until = time.monotonic() + LINGER_S
        while rclpy.ok() and time.monotonic() < linger_until:
            executor.spin_once(timeout_sec=0.05)


def main() -> int:
    rclpy.init(args=sys.argv)
    node = Driver()
    try:
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
